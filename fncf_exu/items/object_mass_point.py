"""Point masses: q = x, M = m I."""
from dataclasses import dataclass

import numpy as np

from fncf_exu.errors import SettingsError
from fncf_exu.items.object_fncf import _vector


@dataclass(eq=False)
class ObjectMassPoint2D:
    """A planar point mass at ``referencePosition`` with ``initialVelocity``."""
    physicsMass: float
    referencePosition: tuple = (0.0, 0.0)
    initialVelocity: tuple = (0.0, 0.0)

    kind = "point"
    flexible = False
    dim = 2

    def resolve(self, planar_scene):
        m = float(self.physicsMass)
        if not (np.isfinite(m) and m > 0):
            raise SettingsError(f"{type(self).__name__}.physicsMass must be finite and > 0, got {self.physicsMass!r}")
        return self

    @property
    def n_coordinates(self):
        return self.dim

    def assemble(self, asm, idx):
        asm.add_mass(idx, float(self.physicsMass) * np.eye(self.dim))
        self.rows = np.zeros(0, dtype=int)

    def initial_coordinates(self):
        return (_vector(self.referencePosition, self.dim, "referencePosition"),
                _vector(self.initialVelocity, self.dim, "initialVelocity"))

    def position_map(self, local_position=None, nodes=None, weights=None):
        if nodes is not None or (local_position is not None and np.any(local_position)):
            raise SettingsError(f"{type(self).__name__} is a point: markers sit at the point itself")
        return np.eye(self.dim), np.zeros(self.dim)

    def direction_map(self, direction):
        raise SettingsError(f"{type(self).__name__} has no orientation")

    def rotation_index(self):
        raise SettingsError(f"{type(self).__name__} has no orientation: use a position marker")

    def translation_index(self):
        return np.arange(self.dim)

    def mass_matrix_local(self):
        return float(self.physicsMass) * np.eye(self.dim)

    def flexible_index(self):
        return np.zeros(0, dtype=int)


@dataclass(eq=False)
class ObjectMassPoint(ObjectMassPoint2D):
    """A point mass in 3D."""
    referencePosition: tuple = (0.0, 0.0, 0.0)
    initialVelocity: tuple = (0.0, 0.0, 0.0)
    dim = 3
