"""Body-frame nodal force patterns on an FNCF body: Q(t) = Σ_j value_j(t) · P_j ρ, with f = A f̄ = G(f̄) ρ.

``LoadBodyNodal``: one magnitude spread over nodes with fixed weights (a :class:`~fncf_exu.items.nodal_load.NodalLoad`).
``LoadBodyNodalTable``: per-step nodal forces (e.g. DEM contacts averaged over the structural step)."""
from dataclasses import dataclass

import numpy as np

from fncf_exu.errors import LoadError
from fncf_exu.system.assembly import TimeFunction


class _BodyNodal:
    """Shared assembly: one time-function column per unit pattern."""

    def check(self, mbs):
        obj = mbs.object_of(self.body, self)
        model = getattr(obj, "model", None)
        if model is None:
            raise LoadError(f"{type(self).__name__} needs an FNCF body, body {self.body} is {type(obj).__name__}")
        nodes = self.nodes
        if nodes.size and (nodes.min() < 0 or nodes.max() >= model.n_nodes):
            bad = int(nodes.max() if nodes.max() >= model.n_nodes else nodes.min())
            raise LoadError(f"load refers to node {bad}, the mesh has nodes 0..{model.n_nodes - 1}")
        return obj, model

    def assemble(self, mbs, asm):
        obj, model = self.check(mbs)
        idx = mbs.coordinate_index(self.body)
        body, lay = obj.body, obj.layout()
        rho = idx[lay.rho]
        modes = model.mode_vectors()
        block = _Columns(self)
        for j, (pattern_nodes, forces) in enumerate(self.unit_forces()):
            fn = asm.function(TimeFunction(lambda t, j=j: block.value(t)[j], table=lambda times, j=j: block.table(times)[:, j],
                                           name=self.describe(j)))
            asm.load_matrix(idx, rho, body.body_load_matrix(lay, pattern_nodes, forces), fn)
            asm.modal_load(self.body, fn, np.einsum("mkc,kc->m", modes[:, pattern_nodes, :], forces))

    equivariant = True


class _Columns:
    """Every pattern's magnitude at once, cached by time (one item, many columns)."""

    def __init__(self, item):
        self.item, self._t, self._key = item, None, None

    def value(self, t):
        if self._t != t:
            self._v, self._t = np.asarray(self.item.values(t), dtype=float), t
        return self._v

    def table(self, times):
        key = (len(times), float(times[0]), float(times[-1])) if len(times) else (0,)
        if self._key != key:
            self._tab, self._key = self.item.table(times), key
        return self._tab


@dataclass(eq=False)
class LoadBodyNodal(_BodyNodal):
    """A body-frame :class:`~fncf_exu.items.nodal_load.NodalLoad` (one magnitude, a fixed nodal pattern)."""
    load: object
    body: int = 0

    @property
    def nodes(self):
        return self.load.nodes

    def unit_forces(self):
        """[(nodes, (k, 2) body-frame forces)] per unit magnitude, one entry per pattern."""
        return [(self.load.nodes, self.load.weights[:, None] * self.load.direction)]

    def values(self, t):
        return [self.load.value(t)]

    def table(self, times):
        """(N, patterns) magnitudes on a time grid; non-finite entries are reported by the caller."""
        table = getattr(self.load.magnitude, "table", None)    # a magnitude with an array form
        if table is not None:
            return np.asarray(table(np.asarray(times, dtype=float)), dtype=float).reshape(len(times), 1)
        return np.array([[self.load.magnitude(t)] for t in times], dtype=float).reshape(len(times), 1)

    def describe(self, j):
        return f"load on nodes {self.load.nodes.tolist()}"


@dataclass(eq=False)
class LoadBodyNodalTable(_BodyNodal):
    """Body-frame nodal forces given per step: ``forces[i]`` (k, 2) act on ``nodes`` during step i, the
    step that ends at ``times[i]``."""
    nodes: np.ndarray
    times: np.ndarray
    forces: np.ndarray
    body: int = 0

    def __post_init__(self):
        self.nodes = np.asarray(self.nodes, dtype=int)
        self.times = np.asarray(self.times, dtype=float)
        self.forces = np.asarray(self.forces, dtype=float)
        if self.forces.shape != (self.times.size, self.nodes.size, 2):
            raise LoadError(f"forces must have shape (steps, nodes, 2) = ({self.times.size}, {self.nodes.size}, 2), "
                            f"got {self.forces.shape}")

    def unit_forces(self):
        out = []
        for node in self.nodes:
            for axis in range(2):
                unit = np.zeros((1, 2))
                unit[0, axis] = 1.0
                out.append((np.array([node]), unit))
        return out

    def _row(self, t):
        if t <= self.times[0]:
            return 0              # the initial accelerations see the first step's load
        i = int(np.searchsorted(self.times, t - 1e-9 * max(1.0, abs(t))))
        if i >= self.times.size or abs(self.times[i] - t) > 1e-9 * max(1.0, abs(t)):
            raise LoadError(f"tabulated load has no step ending at t={t!r} "
                            f"(steps end at {self.times[0]!r} … {self.times[-1]!r})")
        return i

    def values(self, t):
        return self.forces[self._row(t)].ravel()

    def table(self, times):
        t = np.asarray(times, dtype=float)
        tol = 1e-9 * np.maximum(1.0, np.abs(t))
        i = np.searchsorted(self.times, t - tol)
        found = (i < self.times.size) & (np.abs(self.times[np.minimum(i, self.times.size - 1)] - t) <= tol)
        first = t <= self.times[0]          # as :meth:`_row`, on the whole grid at once
        bad = np.flatnonzero(~(first | found))
        if bad.size:
            self._row(float(t[bad[0]]))     # raises the same error
        rows = np.where(first, 0, i)
        return self.forces[rows].reshape(len(times), -1)

    def describe(self, j):
        return f"tabulated load on node {int(self.nodes[j // 2])}"
