"""Prescribed drive and body-frame nodal loads (rotor-cyclic, SPEC §1)."""
import math
from dataclasses import dataclass

import numpy as np

from fncf_exu.errors import LoadError
from fncf_exu.items.nodal_load import NodalLoad  # noqa: F401






@dataclass(frozen=True)
class CyclicForce:
    """F_j(t) = F0 · ½(1 − cos(2π f_c t + j π/2)), SPEC §1."""
    F0: float = 10.0
    frequency: float = 20.0
    phase_index: int = 0

    def __call__(self, t):
        return self.F0 * 0.5 * (1.0 - math.cos(2.0 * math.pi * self.frequency * t + self.phase_index * math.pi / 2))

    def table(self, times):
        """The same on a time array (np.cos and math.cos agree bitwise here: tests/test_regression_rotor.py)."""
        return self.F0 * 0.5 * (1.0 - np.cos(2.0 * math.pi * self.frequency * times + self.phase_index * math.pi / 2))


def rotor_cyclic_loads(mesh, geometry, F0=10.0, frequency=20.0, outer_fraction=0.25):
    """The four paddle loads of rotor-cyclic (SPEC §1): normal to each paddle, against the rotation,
    spread evenly over the leading-edge boundary nodes of its outer 25 %."""
    from fncf_exu.rotor.mesher import paddle_frame, paddle_leading_edge_nodes
    loads = []
    for j in range(geometry.n_paddles):
        nodes = paddle_leading_edge_nodes(mesh, geometry, j, outer_fraction)
        if nodes.size == 0:
            raise LoadError(f"paddle {j} has no leading-edge boundary nodes in its outer {outer_fraction:.0%}")
        _, e_t = paddle_frame(geometry, j)
        loads.append(NodalLoad(nodes, np.full(nodes.size, 1.0 / nodes.size), -e_t,
                               CyclicForce(F0, frequency, j)))
    return loads
