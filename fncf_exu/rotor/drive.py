"""The rotor drive: θ(t) of SPEC §1 (rest until 0.2 s, ω ramp to 100 rpm by 0.3 s), linear or C² (SPEC §12)."""
from dataclasses import dataclass

import numpy as np

from fncf_exu.items.ramp_drive import PROFILES, RampDrive  # noqa: F401


@dataclass(frozen=True)
class RotorDrive(RampDrive):
    """The rotor's :class:`~fncf_exu.items.ramp_drive.RampDrive`.

    >>> drive = RotorDrive()
    >>> round(drive.angular_velocity(0.25), 6), round(drive.angular_velocity(0.5), 6)
    (5.235988, 10.471976)
    >>> smooth = RotorDrive(profile="smooth")
    >>> round(smooth.angular_velocity(0.25), 6), smooth.angle(0.4) == drive.angle(0.4)
    (5.235988, True)
    """
    omega_max: float = 100.0 * 2.0 * np.pi / 60.0   # 100 rpm, SPEC §1
    t_start: float = 0.2
    t_full: float = 0.3
    profile: str = "linear"


def SmoothRotorDrive(omega_max=100.0 * 2.0 * np.pi / 60.0, t_start=0.0, t_full=0.1):
    """C² spin-up from rest (rotor-spin): ``RotorDrive(..., profile="smooth")``.

    >>> drive = SmoothRotorDrive(omega_max=10.0, t_start=0.0, t_full=0.1)
    >>> drive.angular_velocity(0.05), drive.angular_acceleration(0.0), drive.angular_acceleration(0.1)
    (5.0, 0.0, 0.0)
    >>> round(drive.angle(0.2), 12)        # ω_max·ramp/2 during the ramp, then ω_max per second
    1.5
    """
    return RotorDrive(omega_max, t_start, t_full, profile="smooth")
