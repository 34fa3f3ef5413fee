"""Time integration: index-3 generalized-alpha, its compiled kernels, modal basis selection."""
