"""``RigidJoint``: two frames move together (a clamp): positions coincide and the relative orientation
keeps its initial value (one bilinear equation in 2D, three in 3D)."""
from dataclasses import dataclass

import numpy as np

from fncf_exu.items.joint_base import JointBase
from fncf_exu.system.assembly import constrain_affine, constrain_dot


def constrain_relative_angle_2d(mbs, asm, row, m0, m1):
    """(A₀ R(φ₀) e_y)·(A₁ e_x) = sin(θ₁ − θ₀ − φ₀) = 0, φ₀ the initial relative angle."""
    e0, e1 = m0.direction(mbs, [1.0, 0.0]), m1.direction(mbs, [1.0, 0.0])
    a0, a1 = mbs.initial_value(e0), mbs.initial_value(e1)
    phi0 = np.arctan2(a0[0] * a1[1] - a0[1] * a1[0], a0 @ a1)
    constrain_dot(asm, row, m0.direction(mbs, [-np.sin(phi0), np.cos(phi0)]), e1)


@dataclass(eq=False)
class RigidJoint(JointBase):
    markerNumbers: tuple
    needs_frames = (True, True)

    def assemble(self, mbs, asm):
        m0, m1 = self.markers(mbs)
        x0, x1 = self.positions(mbs)
        d = x0.c.size
        self.rows = asm.new_rows(d + (1 if d == 2 else 3), self)
        constrain_affine(asm, self.rows[:d], x1 - x0)
        if d == 2:
            constrain_relative_angle_2d(mbs, asm, self.rows[2], m0, m1)
            return
        E = np.eye(3)
        A0 = np.column_stack([mbs.initial_value(m0.direction(mbs, e)) for e in E])
        A1 = np.column_stack([mbs.initial_value(m1.direction(mbs, e)) for e in E])
        R = A1.T @ A0                       # w_j = R e_j in marker 1's frame maps onto A₀ e_j
        for row, (i, j) in zip(self.rows[3:], ((0, 1), (0, 2), (1, 2))):
            constrain_dot(asm, row, m0.direction(mbs, E[i]), m1.direction(mbs, R[:, j]))

    def reaction_rows(self):
        return self.rows
