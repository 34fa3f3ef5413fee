"""Sensors: what a run stores per step, in Exudyn's vocabulary (``mbs.GetSensorStoredData(sensor)`` gives
[t, values…] rows). Each sensor names the coordinates and multipliers it needs; the solver records only
those, and the values are derived from them afterwards, vectorised."""
from dataclasses import dataclass

import numpy as np

from fncf_exu.errors import SettingsError

POSITION_TYPES = ("Position", "Displacement", "Velocity")


class _Sensor:
    def needs(self, mbs):
        """(full coordinate indices, full multiplier rows) to record."""
        return np.zeros(0, dtype=int), np.zeros(0, dtype=int)


@dataclass(eq=False)
class SensorNodeDeflection(_Sensor):
    """Body-frame deflection Σ_k φ_pk δ_k of a mesh node of an FNCF body (Exudyn's DisplacementLocal)."""
    node: int
    body: int = 0

    def check(self, mbs):
        model = getattr(mbs.object_of(self.body, self), "model", None)
        if model is None:
            raise SettingsError(f"SensorNodeDeflection needs an FNCF body, body {self.body} has no mesh")
        if not 0 <= self.node < model.n_nodes:
            raise SettingsError(f"sensor node {self.node!r} is not in the mesh (0..{model.n_nodes - 1})")

    def needs(self, mbs):
        if self.body == mbs.basis_body:
            return super().needs(mbs)
        obj = mbs.object_of(self.body, self)
        return mbs.coordinate_index(self.body)[obj.layout().delta], np.zeros(0, dtype=int)

    def evaluate(self, mbs, rec):
        obj = mbs.object_of(self.body, self)
        d = obj.model.Phi.shape[0] // obj.model.n_nodes
        Phi = obj.model.Phi[d * self.node:d * self.node + d]
        if self.body == mbs.basis_body:
            return rec.delta @ Phi.T
        return rec.q[:, mbs.coordinate_index(self.body)[obj.layout().delta]] @ Phi.T


@dataclass(eq=False)
class SensorMarker(_Sensor):
    """Global ``Position``, ``Displacement`` (from the initial position) or ``Velocity`` of a marker."""
    markerNumber: int
    outputVariableType: str = "Position"

    def check(self, mbs):
        if self.outputVariableType not in POSITION_TYPES:
            raise SettingsError(f"SensorMarker outputVariableType must be one of {', '.join(POSITION_TYPES)}, "
                                f"got {self.outputVariableType!r}")
        mbs.marker_of(self.markerNumber, self)

    def _map(self, mbs):
        return mbs.marker_of(self.markerNumber, self).position(mbs)

    def needs(self, mbs):
        return self._map(mbs).cols, np.zeros(0, dtype=int)

    def evaluate(self, mbs, rec):
        x = self._map(mbs)
        if self.outputVariableType == "Velocity":
            return rec.v[:, x.cols] @ x.J.T
        pos = rec.q[:, x.cols] @ x.J.T + x.c
        if self.outputVariableType == "Displacement":
            pos = pos - mbs.initial_value(x)
        return pos


@dataclass(eq=False)
class SensorSuperElement(SensorMarker):
    """A mesh node of an FNCF body: ``Position``, ``Displacement``, ``Velocity`` (global) or
    ``DisplacementLocal`` (the body-frame deflection)."""
    bodyNumber: int = 0
    meshNodeNumber: int = 0
    markerNumber: int = None

    def check(self, mbs):
        if self.outputVariableType == "DisplacementLocal":
            self._deflection().check(mbs)
            return
        if self.outputVariableType not in POSITION_TYPES:
            raise SettingsError(f"SensorSuperElement outputVariableType must be DisplacementLocal or one of "
                                f"{', '.join(POSITION_TYPES)}, got {self.outputVariableType!r}")
        self._deflection().check(mbs)

    def _deflection(self):
        return SensorNodeDeflection(self.meshNodeNumber, self.bodyNumber)

    def _map(self, mbs):
        from fncf_exu.items.markers import MarkerNodePosition
        return MarkerNodePosition(self.bodyNumber, self.meshNodeNumber).position(mbs)

    def needs(self, mbs):
        if self.outputVariableType == "DisplacementLocal":
            return self._deflection().needs(mbs)
        return super().needs(mbs)

    def evaluate(self, mbs, rec):
        if self.outputVariableType == "DisplacementLocal":
            return self._deflection().evaluate(mbs, rec)
        return super().evaluate(mbs, rec)


@dataclass(eq=False)
class SensorObject(_Sensor):
    """``Force``: the force a joint exerts on its marker-1 body (global, −λ of its position rows)."""
    objectNumber: int
    outputVariableType: str = "Force"

    def check(self, mbs):
        item = mbs.item_of(self.objectNumber, self)
        if not hasattr(item, "reaction_rows"):
            raise SettingsError(f"SensorObject: object {self.objectNumber} ({type(item).__name__}) has no reaction")
        if self.outputVariableType != "Force":
            raise SettingsError(f"SensorObject outputVariableType must be 'Force', got {self.outputVariableType!r}")

    def _rows(self, mbs):
        item = mbs.item_of(self.objectNumber, self)
        rows = np.asarray(item.reaction_rows(), dtype=int)
        d = getattr(item, "dimension", None) or rows.size
        return rows[:d]

    def needs(self, mbs):
        return np.zeros(0, dtype=int), self._rows(mbs)

    def evaluate(self, mbs, rec):
        return -rec.lam[:, self._rows(mbs)]


ENERGIES = ("kinetic", "elastic", "potential", "total")


@dataclass(eq=False)
class SensorEnergy(_Sensor):
    """The system's ``kinetic`` ½ q̇ᵀMq̇, ``elastic`` ½ qᵀKq (modal strain and springs), ``potential`` of the
    constant, q-independent loads −Q₀ᵀ(q − q(0)) (gravity, constant global forces, spring offsets) or their
    ``total``, which is conserved without damping and time-dependent loads."""
    kind: str = "total"

    def check(self, mbs):
        if self.kind not in ENERGIES:
            raise SettingsError(f"SensorEnergy kind must be one of {', '.join(ENERGIES)}, got {self.kind!r}")

    def needs(self, mbs):
        return np.arange(mbs.full.nq), np.zeros(0, dtype=int)

    def evaluate(self, mbs, rec):
        full = mbs.full
        q, v = rec.q, rec.v
        kinetic = 0.5 * np.einsum("ni,ij,nj->n", v, full.mass, v)
        elastic = 0.5 * np.einsum("ni,ij,nj->n", q, full.stiffness, q)
        potential = -(q - mbs.initial_q_full()) @ mbs.constant_load()
        out = {"kinetic": kinetic, "elastic": elastic, "potential": potential,
               "total": kinetic + elastic + potential}[self.kind]
        return out[:, None]


@dataclass(eq=False)
class SensorBody(_Sensor):
    """``AngularVelocity`` of a body frame (global; planar: about z), from ω̃ = Ȧ Aᵀ."""
    bodyNumber: int
    outputVariableType: str = "AngularVelocity"

    def check(self, mbs):
        if self.outputVariableType != "AngularVelocity":
            raise SettingsError(f"SensorBody outputVariableType must be 'AngularVelocity', got "
                                f"{self.outputVariableType!r}")
        obj = mbs.object_of(self.bodyNumber, self)
        if getattr(obj, "kind", None) not in ("fncf", "rigid"):
            raise SettingsError(f"SensorBody needs a body with an orientation, body {self.bodyNumber} is "
                                f"{type(obj).__name__}")

    def _rho(self, mbs):
        obj = mbs.object_of(self.bodyNumber, self)
        return obj, mbs.coordinate_index(self.bodyNumber)[obj.rotation_index()]

    def needs(self, mbs):
        return self._rho(mbs)[1], np.zeros(0, dtype=int)

    def evaluate(self, mbs, rec):
        obj, rho = self._rho(mbs)
        r, rd = rec.q[:, rho], rec.v[:, rho]
        if rho.size == 2:                       # compact planar: ω = c ṡ − s ċ
            return (r[:, 0] * rd[:, 1] - r[:, 1] * rd[:, 0])[:, None]
        d = int(round(np.sqrt(rho.size)))
        A = r.reshape(-1, d, d).transpose(0, 2, 1)        # column-major vec(A)
        Ad = rd.reshape(-1, d, d).transpose(0, 2, 1)
        W = Ad @ A.transpose(0, 2, 1)
        if d == 2:
            return W[:, 1, 0][:, None]
        return np.column_stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]])


@dataclass(eq=False)
class SensorBodyCoordinates(_Sensor):
    """All coordinates of a body (for drawing it, or any derived output)."""
    bodyNumber: int

    def check(self, mbs):
        mbs.object_of(self.bodyNumber, self)

    def needs(self, mbs):
        return mbs.coordinate_index(self.bodyNumber), np.zeros(0, dtype=int)

    def evaluate(self, mbs, rec):
        return rec.q[:, mbs.coordinate_index(self.bodyNumber)]
