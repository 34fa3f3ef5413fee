"""``ObjectGround``: fixed, no coordinates; markers on it are fixed points and frames."""
from dataclasses import dataclass

import numpy as np

from fncf_exu.errors import SettingsError


@dataclass(eq=False)
class ObjectGround:
    referencePosition: tuple = (0.0, 0.0, 0.0)

    kind = "ground"
    flexible = False
    dim = None          # takes the scene's dimension at Assemble

    def resolve(self, planar_scene):
        self.dim = 2 if planar_scene else 3
        self.origin = np.zeros(self.dim)
        ref = np.asarray(self.referencePosition, dtype=float).ravel()
        self.origin[:min(ref.size, self.dim)] = ref[:self.dim]
        return self

    @property
    def n_coordinates(self):
        return 0

    def assemble(self, asm, idx):
        self.rows = np.zeros(0, dtype=int)

    def initial_coordinates(self):
        return np.zeros(0), np.zeros(0)

    def position_map(self, local_position=None, nodes=None, weights=None):
        if nodes is not None:
            raise SettingsError("ObjectGround has no mesh nodes")
        x = self.origin.copy()
        lp = np.zeros(self.dim) if local_position is None else np.asarray(local_position, dtype=float).ravel()
        x[:min(lp.size, self.dim)] += lp[:self.dim]
        return np.zeros((self.dim, 0)), x

    def direction_map(self, direction):
        n = np.zeros(self.dim)
        d = np.asarray(direction, dtype=float).ravel()
        n[:min(d.size, self.dim)] = d[:self.dim]
        return np.zeros((self.dim, 0)), n

    def rotation_index(self):
        return np.zeros(0, dtype=int)

    def translation_index(self):
        return np.zeros(0, dtype=int)

    def mass_matrix_local(self):
        return np.zeros((0, 0))

    def flexible_index(self):
        return np.zeros(0, dtype=int)
