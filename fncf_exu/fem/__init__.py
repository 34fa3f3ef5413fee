"""Generic finite-element layer: meshes, assembly, modal models."""
