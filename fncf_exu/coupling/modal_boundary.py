"""What a DEM coupling reads off a modal body's boundary, whatever steps the body: mode shapes at boundary points,
their mobility, modal impulses and nodal deflections. Needs ``modes3`` ((m, n, 2) mode shapes per node), ``low``
(the modes that take impulses as velocity jumps) and ``q`` (modal coordinates)."""
import numpy as np


class ModalBoundary:
    def node_deflection(self, node, q=None):
        """Body-frame deflection (2,) of a node."""
        return self.modes3[:, node, :].T @ (self.q if q is None else q)

    def modal_impulse(self, nodes, nodal_impulses):
        """Φᵀ j (m,) of body-frame nodal impulses (k, 2) on ``nodes`` (k,)."""
        return np.einsum("mkc,kc->m", self.modes3[:, nodes, :], nodal_impulses)

    def point_modes(self, i, j, s):
        """(k, m, 2): mode shapes at points on edges (i, j) at parameter s, linear along the edge."""
        s = np.asarray(s, dtype=float)[:, None, None]
        a = np.transpose(self.modes3[:, i, :], (1, 0, 2))
        b = np.transpose(self.modes3[:, j, :], (1, 0, 2))
        return (1.0 - s) * a + s * b

    def mobility(self, phi):
        """(k, 2, 2) body-frame mobility Σ_low φ φᵀ at points with mode shapes ``phi`` (k, m, 2)."""
        low = phi[:, self.low, :]
        return np.einsum("kmc,kmd->kcd", low, low)
