"""A prescribed spin-up θ(t): rest, a linear or a C² (smooth) ω ramp, then constant (SPEC §12)."""
from dataclasses import dataclass

import numpy as np

from fncf_exu.errors import SettingsError

PROFILES = ("linear", "smooth")


@dataclass(frozen=True)
class RampDrive:
    """A prescribed rotation angle θ(t) (for PrescribedRotation): rest, a ramp of ω from ``t_start`` to ``t_full``, then constant.

    ``profile`` "linear": ω rises linearly (θ̈ jumps at both ends of the ramp); "smooth": ω = ω_max·s(τ)
    with s = 10τ³ − 15τ⁴ + 6τ⁵, τ = (t − t_start)/(t_full − t_start), so ω is C² (θ̈ continuous and
    zero at both ends). Both reach the same angle at ``t_full``.

    >>> drive = RampDrive(omega_max=10.0, t_start=0.2, t_full=0.3)
    >>> round(drive.angular_velocity(0.25), 6), drive.angle(0.1)
    (5.0, 0.0)
    >>> smooth = RampDrive(10.0, 0.2, 0.3, profile="smooth")
    >>> round(smooth.angular_velocity(0.25), 6), smooth.angular_acceleration(0.2), smooth.angle(0.4) == drive.angle(0.4)
    (5.0, 0.0, True)
    """
    omega_max: float
    t_start: float
    t_full: float
    profile: str = "linear"

    def __post_init__(self):
        if not (np.isfinite(self.omega_max) and 0 <= self.t_start < self.t_full):
            raise SettingsError(f"drive needs finite omega_max and 0 <= t_start < t_full, got "
                                f"omega_max={self.omega_max!r}, t_start={self.t_start!r}, t_full={self.t_full!r}")
        if self.profile not in PROFILES:
            raise SettingsError(f"unknown drive profile {self.profile!r}; choose one of {', '.join(PROFILES)}")

    def _tau(self, t):
        return (t - self.t_start) / (self.t_full - self.t_start)

    def angular_acceleration(self, t):
        if not self.t_start <= t < self.t_full:
            return 0.0
        ramp = self.t_full - self.t_start
        if self.profile == "linear":
            return self.omega_max / ramp
        tau = self._tau(t)
        return self.omega_max / ramp * 30.0 * tau * tau * (1.0 - tau) ** 2

    def angular_velocity(self, t):
        if t < self.t_start:
            return 0.0
        if t < self.t_full:
            if self.profile == "linear":
                return self.omega_max * (t - self.t_start) / (self.t_full - self.t_start)
            tau = self._tau(t)
            return self.omega_max * tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)
        return self.omega_max

    def angle(self, t):
        ramp = self.t_full - self.t_start
        if t < self.t_start:
            return 0.0
        if t < self.t_full:
            if self.profile == "linear":
                return 0.5 * self.omega_max * (t - self.t_start) ** 2 / ramp
            tau = self._tau(t)
            return self.omega_max * ramp * tau ** 4 * (2.5 - 3.0 * tau + tau * tau)
        return 0.5 * self.omega_max * ramp + self.omega_max * (t - self.t_full)

    # on a time array: the same values bitwise (numpy's powers are not libm's: the ramp keeps the scalar
    # formulas, the constant parts are vectorised)
    def _table(self, times, scalar, after):
        t = np.asarray(times, dtype=float)
        out = np.zeros(t.shape)
        late = t >= self.t_full
        out[late] = after(t[late])
        ramp = (t >= self.t_start) & ~late
        out[ramp] = [scalar(x) for x in t[ramp].tolist()]
        return out

    def angles(self, times):
        ramp = self.t_full - self.t_start
        return self._table(times, self.angle,
                           lambda t: 0.5 * self.omega_max * ramp + self.omega_max * (t - self.t_full))

    def angular_velocities(self, times):
        return self._table(times, self.angular_velocity, lambda t: np.full(t.shape, float(self.omega_max)))

    def angular_accelerations(self, times):
        return self._table(times, self.angular_acceleration, lambda t: np.zeros(t.shape))


@dataclass(frozen=True)
class ConstantSpin:
    """θ(t) = ω t: a steady prescribed spin from t = 0.

    >>> ConstantSpin(2.0).angle(0.5), ConstantSpin(2.0).angular_acceleration(0.5)
    (1.0, 0.0)
    """
    omega: float

    def angle(self, t):
        return self.omega * t

    def angular_velocity(self, t):
        return self.omega

    def angular_acceleration(self, t):
        return 0.0

    def angles(self, times):
        return self.omega * np.asarray(times, dtype=float)

    def angular_velocities(self, times):
        return np.full(np.shape(times), float(self.omega))

    def angular_accelerations(self, times):
        return np.zeros(np.shape(times))
