"""A body-frame force pattern: one magnitude spread over nodes with fixed weights."""
from dataclasses import dataclass

import math

import numpy as np

from fncf_exu.errors import LoadError


@dataclass(frozen=True, eq=False)
class NodalLoad:
    """A body-frame force ``magnitude(t) * direction`` spread over ``nodes`` with ``weights`` (sum 1)."""
    nodes: np.ndarray
    weights: np.ndarray
    direction: np.ndarray          # body-frame unit vector (2,)
    magnitude: object              # callable t -> float [N]

    def __post_init__(self):
        nodes = np.asarray(self.nodes, dtype=int)
        weights = np.asarray(self.weights, dtype=float)
        direction = np.asarray(self.direction, dtype=float)
        if nodes.ndim != 1 or nodes.size == 0 or nodes.shape != weights.shape:
            raise LoadError(f"nodes and weights must be equal-length 1D arrays, got {nodes.shape} and {weights.shape}")
        if not np.all(np.isfinite(weights)) or not np.isclose(weights.sum(), 1.0):
            raise LoadError(f"load weights must be finite and sum to 1, got sum {weights.sum()!r}")
        if direction.shape != (2,) or not np.all(np.isfinite(direction)):
            raise LoadError(f"load direction must be a finite 2-vector, got {direction!r}")
        object.__setattr__(self, "nodes", nodes)
        object.__setattr__(self, "weights", weights)
        object.__setattr__(self, "direction", direction / np.linalg.norm(direction))

    def value(self, t):
        """Force magnitude at time t; a NaN/inf load is an error, not a silent NaN state."""
        f = float(self.magnitude(t))
        if not math.isfinite(f):
            raise LoadError(f"load on nodes {self.nodes.tolist()} is not finite at t={t!r}: {f!r}")
        return f

    def nodal_forces(self, t):
        """(k, 2) body-frame nodal forces at time t."""
        return self.value(t) * self.weights[:, None] * self.direction[None, :]
