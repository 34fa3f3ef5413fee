"""``LoadMassProportional``: a uniform acceleration field on a body (gravity). A uniform translation is
the body's t coordinates, so Q = M[:, t] g: constant (for FNCF, Bᵀ M_FE (1 ⊗ g))."""
from dataclasses import dataclass

import numpy as np

from fncf_exu.errors import LoadError


@dataclass(eq=False)
class LoadMassProportional:
    bodyNumber: int
    loadVector: tuple = (0.0, -9.81, 0.0)

    def assemble(self, mbs, asm):
        obj = mbs.object_of(self.bodyNumber, self)
        idx = mbs.coordinate_index(self.bodyNumber)
        if idx.size == 0:
            raise LoadError(f"LoadMassProportional on body {self.bodyNumber} ({type(obj).__name__}) has no mass")
        d = obj.dim
        g = np.asarray(self.loadVector, dtype=float).ravel()
        g = np.concatenate([g, np.zeros(max(0, d - g.size))])[:d]
        if not np.all(np.isfinite(g)) or (d == 2 and np.asarray(self.loadVector).size == 3
                                          and np.asarray(self.loadVector, dtype=float)[2] != 0):
            raise LoadError(f"LoadMassProportional.loadVector must be finite and in the scene's plane, got "
                            f"{self.loadVector!r}")
        M = obj.mass_matrix_local()
        asm.load_vector(idx, M[:, obj.translation_index()] @ g)
        self.Q, self.idx = M[:, obj.translation_index()] @ g, idx

    def potential(self, q):
        """−Qᵀ q: the field's potential energy (up to a constant)."""
        return -float(self.Q @ q[self.idx])
