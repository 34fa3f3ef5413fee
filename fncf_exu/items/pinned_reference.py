"""``PinnedReference``: the body frame's origin is fixed at the global origin, q_t = 0 (a revolute joint to
ground at the reference point; in 3D a spherical one)."""
from dataclasses import dataclass


@dataclass(eq=False)
class PinnedReference:
    body: int = 0

    equivariant = True

    def bodies(self):
        return (self.body,)

    def assemble(self, mbs, asm):
        obj = mbs.object_of(self.body, self)
        t = mbs.coordinate_index(self.body)[obj.translation_index()]
        self.rows = asm.new_rows(t.size, self)
        asm.constraint_linear(self.rows, t, 1.0)

    def reaction_rows(self):
        return self.rows

    def rotating_rows(self):
        return [self.rows[0]]
