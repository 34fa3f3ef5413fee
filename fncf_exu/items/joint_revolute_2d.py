"""``RevoluteJoint2D``: two markers' positions coincide, x₁ − x₀ = 0 (linear in natural coordinates).
``SphericalJoint`` is the same equation in 3D."""
from dataclasses import dataclass

from fncf_exu.items.joint_base import JointBase
from fncf_exu.system.assembly import constrain_affine


@dataclass(eq=False)
class RevoluteJoint2D(JointBase):
    markerNumbers: tuple
    dimension = 2

    def assemble(self, mbs, asm):
        x0, x1 = self.positions(mbs)
        self.rows = asm.new_rows(self.dimension, self)
        constrain_affine(asm, self.rows, x1 - x0)

    def reaction_rows(self):
        return self.rows


@dataclass(eq=False)
class SphericalJoint(RevoluteJoint2D):
    dimension = 3
