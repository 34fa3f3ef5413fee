"""``LoadForceVector``: a force on a marker, global or body-fixed (f = A f̄), constant or
``loadVectorUserFunction(mbs, t, loadVector)``. Q = Jᵀ f: constant for a global force, linear in ρ for a
body-fixed one."""
from dataclasses import dataclass

import numpy as np

from fncf_exu.errors import LoadError
from fncf_exu.system.assembly import TimeFunction


@dataclass(eq=False)
class LoadForceVector:
    markerNumber: int
    loadVector: tuple = (0.0, 0.0, 0.0)
    bodyFixed: bool = False
    loadVectorUserFunction: object = None

    def assemble(self, mbs, asm):
        marker = mbs.marker_of(self.markerNumber, self)
        x = marker.position(mbs)
        d = x.c.size
        f = np.asarray(self.loadVector, dtype=float).ravel()
        f = np.concatenate([f, np.zeros(max(0, d - f.size))])[:d]
        if not np.all(np.isfinite(f)):
            raise LoadError(f"LoadForceVector.loadVector must be finite, got {self.loadVector!r}")
        n = mbs.item_number(self)
        if self.loadVectorUserFunction is None:
            columns = [(f, 0)]
        else:
            uf, lv = self.loadVectorUserFunction, self.loadVector
            columns = []
            for axis in range(d):
                e = np.zeros(d)
                e[axis] = 1.0
                fn = asm.function(TimeFunction(lambda t, a=axis: np.asarray(uf(mbs, t, lv), dtype=float)[a],
                                               name=f"load {n} (LoadForceVector user function, axis {axis})"))
                columns.append((e, fn))
        for vector, fn in columns:
            if not self.bodyFixed:
                asm.load_vector(x.cols, x.J.T @ vector, fn)
                continue
            if not marker.has_frame and not hasattr(mbs.object_of(marker.bodyNumber, self), "direction_map"):
                raise LoadError(f"a body-fixed LoadForceVector needs a body with an orientation (load {n})")
            obj = mbs.object_of(marker.bodyNumber, self)
            Jn, n0 = obj.direction_map(vector)          # A f̄ = Jn q_body + n0
            idx = mbs.coordinate_index(marker.bodyNumber)
            asm.load_matrix(x.cols, idx, x.J.T @ Jn, fn)
            asm.load_vector(x.cols, x.J.T @ n0, fn)
