"""``CoordinateConstraint``: factorValue1·q₁ − q₀ − offset(t) = 0 on two coordinate markers (Exudyn's
meaning), with an optional ``offsetUserFunction(mbs, t, itemNumber, offset)`` and its time derivative."""
from dataclasses import dataclass

from fncf_exu.errors import SettingsError
from fncf_exu.system.assembly import TimeFunction


@dataclass(eq=False)
class CoordinateConstraint:
    markerNumbers: tuple
    offset: float = 0.0
    factorValue1: float = 1.0
    offsetUserFunction: object = None
    offsetUserFunction_t: object = None

    def bodies(self):
        return ()

    def assemble(self, mbs, asm):
        if len(self.markerNumbers) != 2:
            raise SettingsError(f"CoordinateConstraint needs two markers, got {list(self.markerNumbers)!r}")
        c0, c1 = (mbs.marker_of(k, self).position(mbs) for k in self.markerNumbers)
        if c0.c.size != 1 or c1.c.size != 1:
            raise SettingsError("CoordinateConstraint needs two MarkerBodyCoordinate markers")
        x = c1.scaled([self.factorValue1]) - c0
        self.rows = row = asm.new_rows(1, self)[0]
        if x.cols.size:
            asm.constraint_linear(row, x.cols, x.J[0])
        mbs.claim_coordinates(x.cols, self)
        if self.offsetUserFunction is None:
            if self.offset:
                asm.constraint_constant(row, -float(self.offset))
            return
        uf, uf_t, n, off = self.offsetUserFunction, self.offsetUserFunction_t, mbs.item_number(self), self.offset
        fn = asm.function(TimeFunction(lambda t: uf(mbs, t, n, off),
                                       None if uf_t is None else (lambda t: uf_t(mbs, t, n, off)),
                                       name=f"CoordinateConstraint {n} offsetUserFunction"))
        asm.constraint_constant(row, -1.0, fn)

    def reaction_rows(self):
        return [self.rows]
