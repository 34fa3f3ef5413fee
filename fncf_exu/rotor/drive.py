"""The rotor drive: θ(t) of SPEC §1."""
from dataclasses import dataclass

import numpy as np

from fncf_exu.errors import SettingsError


@dataclass(frozen=True)
class RotorDrive:
    """Prescribed rotation angle: rest, linear ramp of ω from ``t_start`` to ``t_full``, then constant.

    >>> drive = RotorDrive()
    >>> round(drive.angular_velocity(0.25), 6), round(drive.angular_velocity(0.5), 6)
    (5.235988, 10.471976)
    >>> drive.angle(0.1)
    0.0
    """
    omega_max: float = 100.0 * 2.0 * np.pi / 60.0   # 100 rpm, SPEC §1
    t_start: float = 0.2
    t_full: float = 0.3

    def __post_init__(self):
        if not (np.isfinite(self.omega_max) and 0 <= self.t_start < self.t_full):
            raise SettingsError(f"drive needs finite omega_max and 0 <= t_start < t_full, got "
                                f"omega_max={self.omega_max!r}, t_start={self.t_start!r}, t_full={self.t_full!r}")

    def angular_acceleration(self, t):
        return self.omega_max / (self.t_full - self.t_start) if self.t_start <= t < self.t_full else 0.0

    def angular_velocity(self, t):
        ramp = self.t_full - self.t_start
        if t < self.t_start:
            return 0.0
        if t < self.t_full:
            return self.omega_max * (t - self.t_start) / ramp
        return self.omega_max

    def angle(self, t):
        ramp = self.t_full - self.t_start
        if t < self.t_start:
            return 0.0
        if t < self.t_full:
            return 0.5 * self.omega_max * (t - self.t_start) ** 2 / ramp
        return 0.5 * self.omega_max * ramp + self.omega_max * (t - self.t_full)


@dataclass(frozen=True)
class SmoothRotorDrive:
    """C² spin-up: ω = ω_max·s(τ), s = 10τ³ − 15τ⁴ + 6τ⁵, τ = (t − t_start)/(t_full − t_start) in [0, 1]
    (SPEC §12): no jump in θ̈ at either end of the ramp, so no mode is kicked.

    >>> drive = SmoothRotorDrive(omega_max=10.0, t_start=0.0, t_full=0.1)
    >>> drive.angular_velocity(0.05), drive.angular_acceleration(0.0), drive.angular_acceleration(0.1)
    (5.0, 0.0, 0.0)
    >>> round(drive.angle(0.2), 12)        # ω_max·ramp/2 during the ramp, then ω_max per second
    1.5
    """
    omega_max: float = 100.0 * 2.0 * np.pi / 60.0
    t_start: float = 0.0
    t_full: float = 0.1

    def __post_init__(self):
        RotorDrive.__post_init__(self)

    def _tau(self, t):
        return min(max((t - self.t_start) / (self.t_full - self.t_start), 0.0), 1.0)

    def angular_velocity(self, t):
        x = self._tau(t)
        return self.omega_max * x ** 3 * (10 - 15 * x + 6 * x * x)

    def angular_acceleration(self, t):
        x = self._tau(t)
        if x <= 0.0 or x >= 1.0:
            return 0.0
        return self.omega_max * 30 * x * x * (1 - x) ** 2 / (self.t_full - self.t_start)

    def angle(self, t):
        ramp = self.t_full - self.t_start
        if t <= self.t_start:
            return 0.0
        if t < self.t_full:
            x = self._tau(t)
            return self.omega_max * ramp * x ** 4 * (2.5 - 3 * x + x * x)
        return 0.5 * self.omega_max * ramp + self.omega_max * (t - self.t_full)
