"""``CoordinateSpringDamper``: f = k (q₁ − q₀ − offset) + d (q̇₁ − q̇₀) on two coordinate markers."""
from dataclasses import dataclass

from fncf_exu.errors import SettingsError


@dataclass(eq=False)
class CoordinateSpringDamper:
    markerNumbers: tuple
    stiffness: float = 0.0
    damping: float = 0.0
    offset: float = 0.0

    def bodies(self):
        return ()

    def assemble(self, mbs, asm):
        if len(self.markerNumbers) != 2:
            raise SettingsError(f"CoordinateSpringDamper needs two markers, got {list(self.markerNumbers)!r}")
        for name in ("stiffness", "damping"):
            if not float(getattr(self, name)) >= 0:
                raise SettingsError(f"CoordinateSpringDamper.{name} must be >= 0, got {getattr(self, name)!r}")
        c0, c1 = (mbs.marker_of(k, self).position(mbs) for k in self.markerNumbers)
        x = c1 - c0
        J = x.J
        asm.add_stiffness(x.cols, x.cols, self.stiffness * (J.T @ J))
        asm.add_damping(x.cols, x.cols, self.damping * (J.T @ J))
        asm.load_vector(x.cols, -self.stiffness * J.T @ (x.c - self.offset))
        self.x = x

    def energy(self, q):
        e = float(self.x.value(q)[0] - self.offset)
        return 0.5 * self.stiffness * e * e
