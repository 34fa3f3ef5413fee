"""``CartesianSpringDamper``: f = K (x₁ − x₀ − offset) + D (ẋ₁ − ẋ₀) per global axis, +f on marker 0 and −f
on marker 1 (Exudyn's meaning). Marker positions are linear in q, so it adds constant stiffness and
damping matrices and a constant force."""
from dataclasses import dataclass

import numpy as np

from fncf_exu.errors import SettingsError


@dataclass(eq=False)
class CartesianSpringDamper:
    markerNumbers: tuple
    stiffness: tuple = (0.0, 0.0, 0.0)
    damping: tuple = (0.0, 0.0, 0.0)
    offset: tuple = (0.0, 0.0, 0.0)

    def bodies(self):
        return ()

    def assemble(self, mbs, asm):
        if len(self.markerNumbers) != 2:
            raise SettingsError(f"CartesianSpringDamper needs two markers, got {list(self.markerNumbers)!r}")
        x0, x1 = (mbs.marker_of(k, self).position(mbs) for k in self.markerNumbers)
        d = x0.c.size
        k, c, off = (_axes(v, d, name) for v, name in ((self.stiffness, "stiffness"), (self.damping, "damping"),
                                                       (self.offset, "offset")))
        x = x1 - x0
        J = x.J
        asm.add_stiffness(x.cols, x.cols, J.T @ (k[:, None] * J))
        asm.add_damping(x.cols, x.cols, J.T @ (c[:, None] * J))
        asm.load_vector(x.cols, -J.T @ (k * (x.c - off)))
        self.x, self.k, self.c, self.off = x, k, c, off

    def force(self, q, v):
        """The force on marker 0 (global), for sensors and energies."""
        return self.k * (self.x.value(q) - self.off) + self.c * (self.x.J @ v[self.x.cols])

    def energy(self, q):
        e = self.x.value(q) - self.off
        return 0.5 * float(np.sum(self.k * e * e))


def _axes(value, d, name):
    v = np.asarray(value, dtype=float).ravel()
    if v.size == 1:
        v = np.full(d, v[0])
    if v.size == 3 and d == 2:
        v = v[:2]
    if v.shape != (d,) or not np.all(np.isfinite(v)):
        raise SettingsError(f"CartesianSpringDamper.{name} must be {d} finite values, got {value!r}")
    if name != "offset" and np.any(v < 0):
        raise SettingsError(f"CartesianSpringDamper.{name} must be >= 0, got {value!r}")
    return v
