"""``PrescribedRotation``: the body frame's angle about z follows θ(t): ρ₁ cos θ(t) − ρ₀ sin θ(t) = 0 on
the first column of A (one scalar constraint, every form). ``drive`` offers angle(t), angular_velocity(t)
and angular_acceleration(t)."""
from dataclasses import dataclass

import numpy as np

from fncf_exu.system.assembly import TimeFunction


@dataclass(eq=False)
class PrescribedRotation:
    drive: object
    body: int = 0

    def bodies(self):
        return (self.body,)

    def functions(self):
        dr = self.drive
        cos = TimeFunction(lambda t: np.cos(dr.angle(t)),
                           lambda t: -np.sin(dr.angle(t)) * dr.angular_velocity(t),
                           lambda t: (-np.cos(dr.angle(t)) * dr.angular_velocity(t) ** 2
                                      - np.sin(dr.angle(t)) * dr.angular_acceleration(t)),
                           lambda times: np.cos(np.array([dr.angle(t) for t in times])), "drive cos θ")
        sin = TimeFunction(lambda t: np.sin(dr.angle(t)),
                           lambda t: np.cos(dr.angle(t)) * dr.angular_velocity(t),
                           lambda t: (-np.sin(dr.angle(t)) * dr.angular_velocity(t) ** 2
                                      + np.cos(dr.angle(t)) * dr.angular_acceleration(t)),
                           lambda times: np.sin(np.array([dr.angle(t) for t in times])), "drive sin θ")
        return cos, sin

    def assemble(self, mbs, asm):
        obj = mbs.object_of(self.body, self)
        rho = mbs.coordinate_index(self.body)[obj.rotation_index()]
        cos, sin = self.functions()
        f_cos, f_sin = asm.function(cos), asm.function(sin)
        self.rows = row = asm.new_rows(1, self)[0]
        asm.constraint_linear(row, rho[1], 1.0, f_cos)
        asm.constraint_linear(row, rho[0], -1.0, f_sin)
        mbs.claim_rotation(self.body, self)

    def reaction_rows(self):
        return [self.rows]

    equivariant = True

    def rotating_rows(self):
        return []
