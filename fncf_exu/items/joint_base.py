"""What every joint shares: two markers on two different bodies, checked at Assemble."""
import numpy as np

from fncf_exu.errors import SettingsError


class JointBase:
    needs_frames = (False, False)
    dimension = None             # 2 or 3 when the joint's equations fix it

    def markers(self, mbs):
        if len(self.markerNumbers) != 2:
            raise SettingsError(f"{type(self).__name__} needs two markers, got {list(self.markerNumbers)!r}")
        m0, m1 = (mbs.marker_of(k, self) for k in self.markerNumbers)
        b0, b1 = m0.bodyNumber, m1.bodyNumber
        if b0 == b1:
            raise SettingsError(f"{type(self).__name__} joins markers {list(self.markerNumbers)} of the same body "
                                f"{b0}: a joint needs two different bodies")
        for m, needs in zip((m0, m1), self.needs_frames):
            if needs and not m.has_frame:
                raise SettingsError(f"{type(self).__name__} needs a frame marker (MarkerBodyRigid / "
                                    f"MarkerSuperElementRigid), got {type(m).__name__}")
        return m0, m1

    def positions(self, mbs):
        m0, m1 = self.markers(mbs)
        x0, x1 = m0.position(mbs), m1.position(mbs)
        if self.dimension is not None and x0.c.size != self.dimension:
            raise SettingsError(f"{type(self).__name__} is a {self.dimension}D joint, its markers are "
                                f"{x0.c.size}D")
        return x0, x1

    def bodies(self):
        return ()

    @staticmethod
    def perpendicular(v):
        v = np.asarray(v, dtype=float)
        return np.array([-v[1], v[0]])
