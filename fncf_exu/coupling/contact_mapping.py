"""Point forces on a 2D body's surface onto its boundary nodes, conserving force and moment."""
import numpy as np

from fncf_exu.errors import LoadError


class ContactMapper:
    """Maps point forces on the rotor's surface onto its boundary nodes, conserving the resultant force
    and the moment about the reference point (the origin) exactly.

    A force f at p goes to the nearest boundary edge (i, j): linear edge shape functions at the
    projection p* give (1−s) f and s f; the moment (p − p*) × f that the projection misses is put back
    as a couple ±ΔM e⊥/|e|² on the same two nodes.

    >>> import numpy as np
    >>> nodes = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    >>> mapper = ContactMapper(nodes, [(0, 1), (1, 2), (2, 0)])
    >>> idx, f = mapper.map(np.array([[0.25, -0.01]]), np.array([[0.0, 2.0]]))
    >>> np.allclose(f.sum(axis=0), [0.0, 2.0])
    True
    >>> bool(np.isclose((nodes[idx, 0] * f[:, 1] - nodes[idx, 1] * f[:, 0]).sum(), 0.25 * 2.0))
    True
    """

    def __init__(self, nodes, boundary_edges):
        self.nodes = np.asarray(nodes, dtype=float)
        edges = np.asarray(boundary_edges, dtype=int)
        self.i, self.j = edges[:, 0], edges[:, 1]
        self.a = self.nodes[self.i]
        self.e = self.nodes[self.j] - self.a
        self.e2 = np.einsum("kc,kc->k", self.e, self.e)
        if np.any(self.e2 <= 0):
            raise LoadError(f"boundary edge {int(np.argmin(self.e2))} has zero length")
        self.boundary_nodes = np.unique(edges)
        from scipy.spatial import cKDTree
        self._midpoints = cKDTree(self.a + 0.5 * self.e)
        self._candidates = min(4, edges.shape[0])

    def project(self, points):
        """(edge (k,), s (k,), projected points (k, 2)): the nearest boundary edge of each point, as in ``map``."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        _, near = self._midpoints.query(points, k=self._candidates)
        near = near.reshape(points.shape[0], -1)
        rel = points[:, None, :] - self.a[near]
        e_near = self.e[near]
        s = np.clip(np.einsum("pkc,pkc->pk", rel, e_near) / self.e2[near], 0.0, 1.0)
        gap = rel - s[..., None] * e_near
        best = np.argmin(np.einsum("pkc,pkc->pk", gap, gap), axis=1)
        rows = np.arange(points.shape[0])
        edge, s = near[rows, best], s[rows, best]
        return edge, s, self.a[edge] + s[:, None] * self.e[edge]

    def map(self, points, forces):
        """(nodes (2k,), nodal forces (2k, 2)) for body-frame contact ``points`` and ``forces`` (k, 2)."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        forces = np.asarray(forces, dtype=float).reshape(-1, 2)
        if not (np.all(np.isfinite(points)) and np.all(np.isfinite(forces))):
            raise LoadError("contact points or forces are not finite")
        # nearest edge among the few with the nearest midpoints (any edge conserves; this one is local)
        _, near = self._midpoints.query(points, k=self._candidates)
        near = near.reshape(points.shape[0], -1)
        rel = points[:, None, :] - self.a[near]                                 # (k, candidates, 2)
        e_near = self.e[near]
        s = np.clip(np.einsum("pkc,pkc->pk", rel, e_near) / self.e2[near], 0.0, 1.0)
        gap = rel - s[..., None] * e_near
        best = np.argmin(np.einsum("pkc,pkc->pk", gap, gap), axis=1)
        rows = np.arange(points.shape[0])
        edge, s = near[rows, best], s[rows, best]
        e, e2 = self.e[edge], self.e2[edge]
        projected = self.a[edge] + s[:, None] * e
        d = points - projected
        missing = d[:, 0] * forces[:, 1] - d[:, 1] * forces[:, 0]              # (p − p*) × f
        couple = (missing / e2)[:, None] * np.column_stack([-e[:, 1], e[:, 0]])
        f_i = (1.0 - s)[:, None] * forces - couple
        f_j = s[:, None] * forces + couple
        return np.concatenate([self.i[edge], self.j[edge]]), np.concatenate([f_i, f_j])
