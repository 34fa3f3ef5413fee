"""``LoadTorqueVector``: a torque on a body (through a frame marker), constant or
``loadVectorUserFunction(mbs, t, loadVector)``. With δA = δω̃ A the virtual work τ·δω is met by
Q_ρ = ½ (τ × a_i) per column a_i of A (3D and planar vec(A)); compact planar: Q_ρ = τ [−s, c]."""
from dataclasses import dataclass

import numpy as np

from fncf_exu.errors import LoadError
from fncf_exu.system.assembly import TimeFunction


@dataclass(eq=False)
class LoadTorqueVector:
    markerNumber: int
    loadVector: object = 0.0          # scalar about z (planar) or a 3-vector
    loadVectorUserFunction: object = None

    def assemble(self, mbs, asm):
        marker = mbs.marker_of(self.markerNumber, self)
        if not marker.has_frame:
            raise LoadError(f"LoadTorqueVector needs a frame marker (MarkerBodyRigid), got {type(marker).__name__}")
        obj = mbs.object_of(marker.bodyNumber, self)
        rho = mbs.coordinate_index(marker.bodyNumber)[obj.rotation_index()]
        n = mbs.item_number(self)
        tau = np.atleast_1d(np.asarray(self.loadVector, dtype=float)).ravel()
        if self.loadVectorUserFunction is None:
            columns = [(tau, 0)]
        else:
            uf, lv = self.loadVectorUserFunction, self.loadVector
            columns = []
            for axis in range(tau.size):
                e = np.zeros(tau.size)
                e[axis] = 1.0
                fn = asm.function(TimeFunction(lambda t, a=axis: np.atleast_1d(np.asarray(uf(mbs, t, lv), float))[a],
                                               name=f"load {n} (LoadTorqueVector user function)"))
                columns.append((e, fn))
        for torque, fn in columns:
            P = _torque_matrix(obj.spec, torque, n)
            asm.load_matrix(rho, rho, P, fn)


def _torque_matrix(spec, tau, n):
    """P with Q_ρ = P ρ."""
    if spec.d == 2:
        if tau.size not in (1, 3) or (tau.size == 3 and np.any(tau[:2])):
            raise LoadError(f"a planar LoadTorqueVector is a torque about z, got {tau!r} (load {n})")
        tz = float(tau[-1])
        S = np.array([[0.0, -tz], [tz, 0.0]])
        if spec.name == "compact":
            return S                       # ρ = [c, s]: Q = τ [−s, c]
        return 0.5 * np.kron(np.eye(2), S)
    if tau.size != 3:
        raise LoadError(f"a 3D LoadTorqueVector needs a 3-vector, got {tau!r} (load {n})")
    T = np.array([[0, -tau[2], tau[1]], [tau[2], 0, -tau[0]], [-tau[1], tau[0], 0]])
    return 0.5 * np.kron(np.eye(3), T)
