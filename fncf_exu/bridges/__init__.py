"""Bridges to Exudyn: the FNCF body inside an Exudyn mbs, and Exudyn's own FFRF body."""
