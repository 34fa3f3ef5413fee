"""``PrescribedRotation``: the body frame's angle about z follows θ(t): ρ₁ cos θ(t) − ρ₀ sin θ(t) = 0 on
the first column of A (one scalar constraint, every form). ``drive`` offers angle(t), angular_velocity(t)
and angular_acceleration(t)."""
from dataclasses import dataclass

import numpy as np

from fncf_exu.system.assembly import TimeFunction


class _DriveTable:
    """(θ, ω, α, ω²) of a drive on a time array, the last one cached (cos and sin share it). ω² by Python's
    power on the distinct ω: bitwise the scalar functions' ``angular_velocity(t) ** 2``."""

    def __init__(self, drive):
        self.drive, self._key, self._value = drive, None, None

    def get(self, times):
        times = np.asarray(times, dtype=float)
        key = (times.size, float(times[0]), float(times[-1])) if times.size else (0,)
        if self._key != key:
            dr = self.drive
            if hasattr(dr, "angles"):
                w = dr.angular_velocities(times)
                distinct, where = np.unique(w, return_inverse=True)
                w2 = np.array([x ** 2 for x in distinct.tolist()], dtype=float)[where.ravel()]
                self._value = (dr.angles(times), w, dr.angular_accelerations(times), w2)
            else:
                self._value = (np.array([dr.angle(t) for t in times], dtype=float), None, None, None)
            self._key = key
        return self._value


@dataclass(eq=False)
class PrescribedRotation:
    drive: object
    body: int = 0

    def bodies(self):
        return (self.body,)

    def functions(self):
        dr = self.drive
        tab = _DriveTable(dr)
        vec = hasattr(dr, "angles")         # a drive with array methods (RampDrive, ConstantSpin)
        cos = TimeFunction(lambda t: np.cos(dr.angle(t)),
                           lambda t: -np.sin(dr.angle(t)) * dr.angular_velocity(t),
                           lambda t: (-np.cos(dr.angle(t)) * dr.angular_velocity(t) ** 2
                                      - np.sin(dr.angle(t)) * dr.angular_acceleration(t)),
                           lambda times: np.cos(tab.get(times)[0]), "drive cos θ",
                           (lambda times: -np.sin(tab.get(times)[0]) * tab.get(times)[1]) if vec else None,
                           (lambda times: (-np.cos(tab.get(times)[0]) * tab.get(times)[3]
                                           - np.sin(tab.get(times)[0]) * tab.get(times)[2])) if vec else None)
        sin = TimeFunction(lambda t: np.sin(dr.angle(t)),
                           lambda t: np.cos(dr.angle(t)) * dr.angular_velocity(t),
                           lambda t: (-np.sin(dr.angle(t)) * dr.angular_velocity(t) ** 2
                                      + np.cos(dr.angle(t)) * dr.angular_acceleration(t)),
                           lambda times: np.sin(tab.get(times)[0]), "drive sin θ",
                           (lambda times: np.cos(tab.get(times)[0]) * tab.get(times)[1]) if vec else None,
                           (lambda times: (-np.sin(tab.get(times)[0]) * tab.get(times)[3]
                                           + np.cos(tab.get(times)[0]) * tab.get(times)[2])) if vec else None)
        return cos, sin

    def assemble(self, mbs, asm):
        obj = mbs.object_of(self.body, self)
        rho = mbs.coordinate_index(self.body)[obj.rotation_index()]
        cos, sin = self.functions()
        f_cos, f_sin = asm.function(cos), asm.function(sin)
        self.function_indices = (f_cos, f_sin)     # the co-rotational step's W = θ̇ from their tables
        self.rows = row = asm.new_rows(1, self)[0]
        asm.constraint_linear(row, rho[1], 1.0, f_cos)
        asm.constraint_linear(row, rho[0], -1.0, f_sin)
        mbs.claim_rotation(self.body, self)

    def reaction_rows(self):
        return [self.rows]

    equivariant = True

    def rotating_rows(self):
        return []
