"""``PrismaticJoint2D``: marker 1 slides along ``axisMarker0`` of marker 0's frame: the normal A₀ n̄ is
perpendicular to x₁ − x₀ (bilinear); with ``constrainRotation`` the relative angle keeps its initial value."""
from dataclasses import dataclass

import numpy as np

from fncf_exu.errors import SettingsError
from fncf_exu.items.joint_base import JointBase
from fncf_exu.items.joint_rigid import constrain_relative_angle_2d
from fncf_exu.system.assembly import constrain_dot


@dataclass(eq=False)
class PrismaticJoint2D(JointBase):
    markerNumbers: tuple
    axisMarker0: tuple = (1.0, 0.0)
    constrainRotation: bool = None       # default: when marker 1 has a frame
    needs_frames = (True, False)
    dimension = 2

    def assemble(self, mbs, asm):
        m0, m1 = self.markers(mbs)
        x0, x1 = self.positions(mbs)
        axis = np.asarray(self.axisMarker0, dtype=float)
        if axis.shape != (2,) or not np.all(np.isfinite(axis)) or np.linalg.norm(axis) == 0:
            raise SettingsError(f"PrismaticJoint2D.axisMarker0 must be a non-zero 2-vector, got {self.axisMarker0!r}")
        n0 = m0.direction(mbs, self.perpendicular(axis / np.linalg.norm(axis)))
        rotation = m1.has_frame if self.constrainRotation is None else bool(self.constrainRotation)
        if rotation and not m1.has_frame:
            raise SettingsError("PrismaticJoint2D with constrainRotation needs a frame marker as marker 1")
        self.rows = asm.new_rows(1 + int(rotation), self)
        constrain_dot(asm, self.rows[0], n0, x1 - x0, mbs.initial_value(n0, x1 - x0))
        if rotation:
            constrain_relative_angle_2d(mbs, asm, self.rows[1], m0, m1)

    def reaction_rows(self):
        return self.rows
