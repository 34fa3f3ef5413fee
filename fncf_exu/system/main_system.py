"""An Exudyn-style system for FNCF bodies: ``mbs``, objects, constraints, loads, sensors, ``SolveDynamic``.

>>> import fncf_exu as fx
>>> settings = fx.SimulationSettings()
>>> settings.timeIntegration.numberOfSteps = 100
>>> settings.timeIntegration.endTime = 0.01
>>> settings.timeIntegration.generalizedAlpha.spectralRadius
0.9
>>> settings.timeIntegration.stepSize
0.0001
"""
import sys
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from fncf_exu.solvers.basis import FixedBasis
from fncf_exu.items.body_fncf import FNCFBody, resolve_form
from fncf_exu.errors import LoadError, SettingsError, SolverDivergenceError
from fncf_exu.solvers.generalized_alpha import GeneralizedAlpha, GeneralizedAlphaSettings, NewtonSettings, State


# ---- settings, in Exudyn's vocabulary -----------------------------------------------------------
@dataclass
class TimeIntegrationSettings:
    numberOfSteps: int = 10000
    endTime: float = 1.0
    startTime: float = 0.0
    verboseMode: int = 0
    generalizedAlpha: GeneralizedAlphaSettings = field(default_factory=GeneralizedAlphaSettings)
    newton: NewtonSettings = field(default_factory=NewtonSettings)

    @property
    def stepSize(self):
        return (self.endTime - self.startTime) / self.numberOfSteps

    def validate(self):
        n, t0, t1 = self.numberOfSteps, self.startTime, self.endTime
        if not (isinstance(n, (int, np.integer)) and n >= 1):
            raise SettingsError(f"timeIntegration.numberOfSteps must be an integer >= 1, got {n!r}")
        if not (np.isfinite(t0) and np.isfinite(t1) and t1 > t0):
            raise SettingsError(f"timeIntegration.endTime must be finite and > startTime={t0!r}, got {t1!r}")
        self.newton.validate()
        self.generalizedAlpha.validate()


@dataclass
class SimulationSettings:
    timeIntegration: TimeIntegrationSettings = field(default_factory=TimeIntegrationSettings)
    factorizationCacheSize: int = 64
    engine: str = "numba"          # "numpy": the reference Newton loop in Python
    maximumDeflection: float = None   # m; default half the body's radius: beyond it a linear modal body is garbage
    checkpointEvery: float = 0.0   # seconds of simulated time between checkpoints (0: none)
    checkpointFile: str = None


def time_step_settings(dt, t_end, t_start=0.0):
    """Settings for a step size ``dt``; the step count must divide the interval (no silent rounding)."""
    if not (np.isfinite(dt) and dt > 0):
        raise SettingsError(f"time step dt must be finite and > 0, got {dt!r}")
    if not (np.isfinite(t_end) and t_end > t_start):
        raise SettingsError(f"t_end must be finite and > {t_start!r}, got {t_end!r}")
    steps = (t_end - t_start) / dt
    n = int(round(steps))
    if n < 1 or abs(steps - n) > 1e-9 * max(1.0, steps):
        raise SettingsError(f"t_end - t_start = {t_end - t_start!r} is not a whole number of steps dt={dt!r}")
    settings = SimulationSettings()
    settings.timeIntegration.numberOfSteps = n
    settings.timeIntegration.endTime = t_end
    settings.timeIntegration.startTime = t_start
    return settings


# ---- items of a system --------------------------------------------------------------------------
@dataclass(eq=False)
class ObjectFNCF:
    """An FNCF flexible body of ``model`` in ``form`` (auto | 3d | planar | compact)."""
    model: object
    form: str = "auto"
    initialModalCoordinates: np.ndarray = None      # δ(0), all modes
    initialModalVelocities: np.ndarray = None       # δ̇(0)
    initialVelocity: np.ndarray = None              # q̇_t(0) of the reference point (d,)
    initialAngularVelocity: np.ndarray = None       # ω(0) (3,), global; planar forms: only ω_z. Needs no drive.


@dataclass(eq=False)
class PinnedReference:
    """Fixes the body's reference point (the mesh origin): q_t = 0."""
    body: int = 0


@dataclass(eq=False)
class PrescribedRotation:
    """Prescribes the frame angle θ(t) about z with one scalar constraint ρ₁cos θ − ρ₀ sin θ = 0.

    ``drive`` offers angle(t), angular_velocity(t), angular_acceleration(t).
    """
    drive: object
    body: int = 0


@dataclass(eq=False)
class LoadBodyNodal:
    """A body-frame :class:`~fncf_exu.rotor.loads.NodalLoad` (one magnitude, a fixed nodal pattern)."""
    load: object
    body: int = 0

    # Every load item offers unit patterns and their magnitudes: Q(t) = Σ_j value_j(t) · pattern_j ρ.
    @property
    def nodes(self):
        return self.load.nodes

    def unit_forces(self):
        """[(nodes, (k, 2) body-frame forces)] per unit magnitude, one entry per pattern."""
        return [(self.load.nodes, self.load.weights[:, None] * self.load.direction)]

    def values(self, t):
        return [self.load.value(t)]

    def table(self, times):
        """(N, patterns) magnitudes on a time grid; non-finite entries are reported by the caller."""
        return np.array([[self.load.magnitude(t)] for t in times], dtype=float).reshape(len(times), 1)

    def describe(self, j):
        return f"load on nodes {self.load.nodes.tolist()}"


@dataclass(eq=False)
class LoadBodyNodalTable:
    """Body-frame nodal forces given per step: ``forces[i]`` (k, 2) act on ``nodes`` during step i, the
    step that ends at ``times[i]`` (e.g. DEM contact forces averaged over the structural step)."""
    nodes: np.ndarray
    times: np.ndarray
    forces: np.ndarray
    body: int = 0

    def __post_init__(self):
        self.nodes = np.asarray(self.nodes, dtype=int)
        self.times = np.asarray(self.times, dtype=float)
        self.forces = np.asarray(self.forces, dtype=float)
        if self.forces.shape != (self.times.size, self.nodes.size, 2):
            raise LoadError(f"forces must have shape (steps, nodes, 2) = ({self.times.size}, {self.nodes.size}, 2), "
                            f"got {self.forces.shape}")

    def unit_forces(self):
        out = []
        for node in self.nodes:
            for axis in range(2):
                unit = np.zeros((1, 2))
                unit[0, axis] = 1.0
                out.append((np.array([node]), unit))
        return out

    def _row(self, t):
        if t <= self.times[0]:
            return 0              # the initial accelerations see the first step's load
        i = int(np.searchsorted(self.times, t - 1e-9 * max(1.0, abs(t))))
        if i >= self.times.size or abs(self.times[i] - t) > 1e-9 * max(1.0, abs(t)):
            raise LoadError(f"tabulated load has no step ending at t={t!r} "
                            f"(steps end at {self.times[0]!r} … {self.times[-1]!r})")
        return i

    def values(self, t):
        return self.forces[self._row(t)].ravel()

    def table(self, times):
        rows = [self._row(t) for t in times]
        return self.forces[rows].reshape(len(times), -1)

    def describe(self, j):
        return f"tabulated load on node {int(self.nodes[j // 2])}"


@dataclass(eq=False)
class SensorNodeDeflection:
    """Body-frame deflection (2,) of a mesh node."""
    node: int
    body: int = 0


class MainSystem:
    """Holds one FNCF body with its constraints, loads and sensors (``mbs`` in Exudyn's words)."""

    def __init__(self):
        self.objects, self.constraints, self.loads, self.sensors = [], [], [], []
        self.body = None
        self.form = None
        self._load_values_t = None

    def AddObject(self, item):
        if not isinstance(item, ObjectFNCF):
            raise SettingsError(f"AddObject expects ObjectFNCF, got {type(item).__name__}")
        if self.objects:
            raise SettingsError("this system holds one FNCF body; a second body is not supported yet")
        self.objects.append(item)
        return len(self.objects) - 1

    def AddConstraint(self, item):
        self.constraints.append(item)
        return len(self.constraints) - 1

    def AddLoad(self, item):
        nodes = item.nodes
        n = self.objects[item.body].model.n_nodes
        if nodes.min() < 0 or nodes.max() >= n:
            raise LoadError(f"load refers to node {int(nodes.max() if nodes.max() >= n else nodes.min())}, "
                            f"the mesh has nodes 0..{n - 1}")
        self.loads.append(item)
        return len(self.loads) - 1

    def AddSensor(self, item):
        n = self.objects[item.body].model.n_nodes
        if not 0 <= item.node < n:
            raise SettingsError(f"sensor node {item.node!r} is not in the mesh (0..{n - 1})")
        self.sensors.append(item)
        return len(self.sensors) - 1

    def Assemble(self):
        if not self.objects:
            raise SettingsError("the system has no body; call mbs.AddObject(ObjectFNCF(...)) first")
        obj = self.objects[0]
        self.form = resolve_form(obj.form, planar_scene=True)   # every item here lies in the xy plane
        self.body = FNCFBody(obj.model, self.form)
        self.pinned = any(isinstance(c, PinnedReference) for c in self.constraints)
        drives = [c for c in self.constraints if isinstance(c, PrescribedRotation)]
        if len(drives) > 1:
            raise SettingsError("only one PrescribedRotation per body")
        self.drive = drives[0].drive if drives else None
        return self

    def load_values(self, t):
        """Magnitudes of every load at t, evaluated once per t for all active sets."""
        if self._load_values_t != t:
            self._load_values = np.array([v for item in self.loads for v in item.values(t)], dtype=float)
            self._load_values_t = t
        return self._load_values

    def problem(self, active_modes):
        """The equations on one active set; cached (bounded), so returning to a set costs nothing."""
        key = None if active_modes is None else tuple(int(k) for k in active_modes)
        cache = self.__dict__.setdefault("_problems", OrderedDict())
        problem = cache.get(key)
        if problem is None:
            problem = cache[key] = AssembledProblem(self, self.body.layout(active_modes))
            while len(cache) > 64:
                cache.popitem(last=False)
        cache.move_to_end(key)
        return problem


class AssembledProblem:
    """Equations of one system on one active mode set, in the integrator's protocol."""

    def __init__(self, mbs, lay):
        self.mbs, self.body, self.lay = mbs, mbs.body, lay
        self.key = (id(mbs), tuple(lay.active_modes))
        self.active_modes = lay.active_modes
        self.n_rigid = self.body.d + self.body.r
        self.mass = lay.mass
        self.kdiag = lay.stiffness_diag
        d = self.body.d
        self.n_pin = d if mbs.pinned else 0
        self.n_drive = 1 if mbs.drive is not None else 0
        self.nc = lay.nc + self.n_pin + self.n_drive
        full = mbs.__dict__.get("_full_load_patterns")
        if full is None:                      # built once on the full set; every active set selects rows
            full_lay = self.body.layout(None)
            units = [u for item in mbs.loads for u in item.unit_forces()]
            full = mbs._full_load_patterns = np.array(
                [self.body.body_load_matrix(full_lay, nodes, forces) for nodes, forces in units]
            ).reshape(len(units), full_lay.nq, self.body.r)
        self.load_patterns = np.ascontiguousarray(full[:, lay.full_index, :])
        self._patterns_flat = self.load_patterns.reshape(self.load_patterns.shape[0], lay.nq * self.body.r)
        self._load_t = None
        self._rotating_pairs()

    def _rotating_pairs(self):
        """Index pairs (x, y) of the stacked [q; λ] that turn with the frame: t, columns of A, γ_k, their multipliers."""
        lay, d = self.lay, self.body.d
        L = self.body.spec.column_length
        xs = [lay.t[0]] + list(lay.rho[0::L]) + list(lay.gamma[0::L])
        nq = lay.nq
        bil = nq + lay.n_orth + np.arange(lay.n_bilinear)
        xs += list(bil[0::L])
        if self.n_pin:
            xs.append(nq + lay.nc)
        self._px = np.array(xs, dtype=int)
        self._py = self._px + 1

    @property
    def modal_patterns(self):
        """(n_loads, m): φ_kᵀ (w e) of each body-frame load per unit magnitude, every mode."""
        self.modal_load(0.0, None) if "_modal_load_patterns" not in self.mbs.__dict__ else None
        return self.mbs._modal_load_patterns

    def full_problem(self):
        return self.mbs.problem(None)

    @property
    def unknown_index(self):
        """Positions of this set's [q; λ] inside the full set's [q; λ]."""
        idx = getattr(self, "_unknown_index", None)
        if idx is None:
            lay, body = self.lay, self.body
            nq_full = body.nq_full
            bilinear = lay.n_orth + (body.r * lay.active_modes[:, None] + np.arange(body.r)).ravel()
            tail = lay.n_orth + body.m * body.r + np.arange(self.n_pin + self.n_drive)
            idx = self._unknown_index = np.concatenate([lay.full_index, nq_full + np.arange(lay.n_orth),
                                                        nq_full + bilinear, nq_full + tail])
        return idx

    def modal_load(self, t, state):
        """f_k for every mode (m,): φ_kᵀ f̄ of the body-frame loads minus the inertia of the frame's
        acceleration, ρᵀ M_{γ_k, frame} q̈_frame. Quasi-statically δ_k = f_k / ω_k²."""
        body, lay = self.body, self.lay
        patterns = self.mbs.__dict__.get("_modal_load_patterns")
        if patterns is None:
            modes = body.model.mode_vectors()
            units = [u for item in self.mbs.loads for u in item.unit_forces()]
            patterns = np.array([np.einsum("mkc,kc->m", modes[:, nodes, :], forces) for nodes, forces in units])
            self.mbs._modal_load_patterns = patterns.reshape(len(units), body.m)
            patterns = self.mbs._modal_load_patterns
        values = self.mbs.load_values(t)
        f = values @ patterns if values.size else np.zeros(body.m)
        if state is None:
            return f
        rho = state.q[lay.rho]
        inertia = (body.mass_gamma_frame @ state.a[:self.n_rigid]).reshape(body.m, body.r) @ rho
        return f - inertia

    def modal_load_rate(self, t, t_previous):
        """ḟ_k of the external loads by a backward difference (zero at the first step)."""
        if t_previous is None:
            return np.zeros(self.body.m)
        self.modal_load(t, None)
        values = self.mbs.load_values(t)
        values_previous = np.array([v for item in self.mbs.loads for v in item.values(t_previous)], dtype=float)
        return (values - values_previous) @ self.mbs._modal_load_patterns / (t - t_previous)

    def drive_angle(self, t):
        return float(self.mbs.drive.angle(t)) if self.n_drive else 0.0

    def drive_rates(self, t):
        """(ω, ω̇) of the drive at t, for c_t and c_tt of the projection (zeros without a drive)."""
        if not self.n_drive:
            return 0.0, 0.0
        return float(self.mbs.drive.angular_velocity(t)), float(self.mbs.drive.angular_acceleration(t))

    def kernel_data(self):
        """Flat arrays and sizes for :func:`fncf_exu.solvers.kernels.newton_step`."""
        kd = getattr(self, "_kernel_data", None)
        if kd is None:
            spec = self.body.spec
            kd = self._kernel_data = SimpleNamespace(
                mass=np.ascontiguousarray(self.mass), kdiag=self.kdiag, d=spec.d, r=spec.r, L=spec.column_length,
                ma=self.lay.ma, pairs=np.array(spec.orthonormal_pairs, dtype=np.int64), n_pin=self.n_pin,
                has_drive=bool(self.n_drive), px=self._px.astype(np.int64), py=self._py.astype(np.int64),
                n_rigid=self.n_rigid)
        return kd

    def frame_angle(self, q):
        rho = np.real(q[self.lay.rho])
        return float(np.arctan2(rho[1], rho[0]))

    def rotate(self, x, phi):
        if phi == 0.0:
            return x
        c, s = np.cos(phi), np.sin(phi)
        out = x.copy()
        xa, ya = x[self._px], x[self._py]
        out[self._px] = c * xa - s * ya
        out[self._py] = s * xa + c * ya
        return out

    def load_matrix(self, t):
        """P(t) with Q = P ρ (body-frame loads)."""
        if self._load_t != t:
            values = self.mbs.load_values(t)
            self._P = (values @ self._patterns_flat).reshape(self.lay.nq, self.body.r) if values.size else \
                np.zeros((self.lay.nq, self.body.r))
            self._load_t = t
        return self._P

    def residual(self, t, q, a, lam):
        lay = self.lay
        r = self.mass @ a + self.kdiag * q - self.load_matrix(t) @ q[lay.rho]
        r += self.body.constraint_jacobian_T_times(lay, q, lam[:lay.nc])
        k = lay.nc
        if self.n_pin:
            r[lay.t] += lam[k:k + self.n_pin]
            k += self.n_pin
        if self.n_drive:
            th = self.mbs.drive.angle(t)
            r[lay.rho[0]] -= np.sin(th) * lam[k]
            r[lay.rho[1]] += np.cos(th) * lam[k]
        return r

    def constraints(self, t, q):
        lay = self.lay
        parts = [self.body.constraints(lay, q)]
        if self.n_pin:
            parts.append(q[lay.t])
        if self.n_drive:
            th = self.mbs.drive.angle(t)
            rho = q[lay.rho]
            parts.append([rho[1] * np.cos(th) - rho[0] * np.sin(th)])
        return np.concatenate(parts)

    def jacobians(self, t, q, lam):
        lay = self.lay
        Kt = self.body.constraint_hessian(lay, lam[:lay.nc])
        Kt[np.diag_indices(lay.nq)] += self.kdiag
        Kt[:, lay.rho] -= self.load_matrix(t)
        rows = [self.body.constraint_jacobian(lay, q)]
        if self.n_pin:
            pin = np.zeros((self.n_pin, lay.nq))
            pin[np.arange(self.n_pin), lay.t] = 1.0
            rows.append(pin)
        if self.n_drive:
            th = self.mbs.drive.angle(t)
            row = np.zeros((1, lay.nq))
            row[0, lay.rho[0]], row[0, lay.rho[1]] = -np.sin(th), np.cos(th)
            rows.append(row)
        return Kt, np.vstack(rows)

    def acceleration_constraint_term(self, t, q, v):
        lay = self.lay
        parts = [self.body.constraint_velocity_term(lay, v)]
        if self.n_pin:
            parts.append(np.zeros(self.n_pin))
        if self.n_drive:
            drive = self.mbs.drive
            th, w, dw = drive.angle(t), drive.angular_velocity(t), drive.angular_acceleration(t)
            c, s = np.cos(th), np.sin(th)
            rho, rho_d = q[lay.rho], v[lay.rho]
            parts.append([-2 * w * (rho_d[1] * s + rho_d[0] * c) - dw * (rho[1] * s + rho[0] * c)
                          - w * w * (rho[1] * c - rho[0] * s)])
        return np.concatenate(parts)

    def constraint_rate_term(self, t, q):
        """c_t = ∂c/∂t: nonzero only on the drive row, −ω (ρ₁ sin θ + ρ₀ cos θ)."""
        out = np.zeros(self.nc, dtype=q.dtype)
        if self.n_drive:
            drive, rho = self.mbs.drive, q[self.lay.rho]
            th, w = drive.angle(t), drive.angular_velocity(t)
            out[-1] = -w * (rho[1] * np.sin(th) + rho[0] * np.cos(th))
        return out

    def initial_coordinates(self, t, delta=None, delta_dot=None):
        """Consistent (q, v) at time t with the drive's angle and rate and the given modal state."""
        body, lay, spec = self.body, self.lay, self.body.spec
        theta = self.mbs.drive.angle(t) if self.mbs.drive else 0.0
        omega = self.mbs.drive.angular_velocity(t) if self.mbs.drive else 0.0
        obj = self.mbs.objects[0]
        w0 = None if obj.initialAngularVelocity is None else np.asarray(obj.initialAngularVelocity, dtype=float)
        if w0 is not None:
            if w0.shape != (3,) or not np.all(np.isfinite(w0)):
                raise SettingsError(f"initialAngularVelocity must be a finite 3-vector, got {obj.initialAngularVelocity!r}")
            if self.mbs.drive is not None:
                raise SettingsError("initialAngularVelocity conflicts with a PrescribedRotation (the drive sets ω)")
            if spec.name != "3d" and np.any(w0[:2] != 0.0):
                raise SettingsError(f"a planar form spins about z only; initialAngularVelocity {w0.tolist()} "
                                    f"needs form '3d'")
            omega = float(w0[2])
        delta = np.zeros(lay.ma) if delta is None else np.asarray(delta, dtype=float)[lay.active_modes]
        delta_dot = np.zeros(lay.ma) if delta_dot is None else np.asarray(delta_dot, float)[lay.active_modes]
        q = body.initial_coordinates(lay, theta, delta)
        rho = spec.rho_of_angle(theta)
        rho_dot = omega * spec.rho_of_angle(theta + np.pi / 2) if spec.name == "compact" else \
            omega * _planar_rotation_rate(spec, theta)
        if w0 is not None and spec.name == "3d":        # Ȧ = ω̃ A
            A = spec.rotation(rho)
            W = np.array([[0.0, -w0[2], w0[1]], [w0[2], 0.0, -w0[0]], [-w0[1], w0[0], 0.0]])
            rho_dot = (W @ A).flatten(order="F")
        v = np.zeros(lay.nq)
        v[lay.rho] = rho_dot
        if obj.initialVelocity is not None:
            v0 = np.asarray(obj.initialVelocity, dtype=float)
            if v0.shape != (body.d,) or not np.all(np.isfinite(v0)):
                raise SettingsError(f"initialVelocity must be a finite {body.d}-vector, got {obj.initialVelocity!r}")
            if self.mbs.pinned and np.any(v0 != 0.0):
                raise SettingsError("initialVelocity conflicts with PinnedReference (the reference point is fixed)")
            v[lay.t] = v0
        v[lay.delta] = delta_dot
        v[lay.gamma] = (np.outer(delta_dot, rho) + np.outer(delta, rho_dot)).ravel()
        return q, v


def _planar_rotation_rate(spec, theta):
    """dρ/dθ for the vec(A) forms."""
    c, s = np.cos(theta), np.sin(theta)
    dA = np.zeros((spec.d, spec.d))
    dA[:2, :2] = [[-s, -c], [c, -s]]
    return dA.flatten(order="F")


# ---- results and the solve ----------------------------------------------------------------------
class Result:
    """Per-step records of a run; arrays are cut to the steps actually completed.

    The loop stores only t, δ, δ̇, the active set and the constraint residual; sensors and energies
    are derived from them in :meth:`arrays`, vectorised.
    """

    def __init__(self, n_steps, body, sensor_nodes):
        m = body.m
        self.body, self.sensor_nodes = body, list(sensor_nodes)
        self.t = np.full(n_steps, np.nan)
        self.delta = np.zeros((n_steps, m))
        self.delta_dot = np.zeros((n_steps, m))
        self.active_modes = np.zeros((n_steps, m), dtype=bool)
        self.selection_energy = None              # per-mode energy the basis selected on, if any
        self.constraint_residual = np.full(n_steps, np.nan)
        self.completed = 0
        self.info = {}
        self.final_state = None                   # (problem, State) after the last completed step

    def modal_energy_total(self, i):
        """Σ_k ½ δ̇_k² + ½ ω_k² δ_k² at recorded step i."""
        return float(np.sum(0.5 * self.delta_dot[i] ** 2 + 0.5 * (self.body.omega * self.delta[i]) ** 2))

    def arrays(self):
        k = self.completed
        delta, delta_dot = self.delta[:k], self.delta_dot[:k]
        Phi, omega = self.body.model.Phi, self.body.omega
        sensors = np.stack([delta @ Phi[2 * p:2 * p + 2].T for p in self.sensor_nodes], axis=1) \
            if self.sensor_nodes else np.zeros((k, 0, 2))
        modal = 0.5 * delta_dot ** 2 + 0.5 * (omega * delta) ** 2
        energy = modal if self.selection_energy is None else self.selection_energy[:k]
        active = self.active_modes[:k]
        return {"t": self.t[:k], "sensor_values": sensors, "active_modes": active,
                "n_active": active.sum(axis=1), "mode_energy": energy, "flexible_energy": modal.sum(axis=1),
                "constraint_residual": self.constraint_residual[:k]}


def SolveDynamic(mbs, simulationSettings=None, basis=None, progress=None, resume=None):
    """Integrate ``mbs`` with index-3 generalized-α. Returns a :class:`Result`.

    On a solver failure or a non-finite load, the raised error carries ``partial_result``. With
    ``settings.checkpointEvery`` > 0 the state and the records so far go to ``settings.checkpointFile``
    every that many seconds of simulated time; ``resume`` (such a file) continues a run from it.
    """
    settings = simulationSettings or SimulationSettings()
    ti = settings.timeIntegration
    ti.validate()
    if mbs.body is None:
        mbs.Assemble()
    body = mbs.body
    m = body.m
    basis = basis or FixedBasis(m)
    solver = GeneralizedAlpha(ti.generalizedAlpha, ti.newton, settings.factorizationCacheSize, settings.engine)
    n_steps, h, t0 = ti.numberOfSteps, ti.stepSize, ti.startTime
    result = Result(n_steps, body, [sensor.node for sensor in mbs.sensors])
    obj = mbs.objects[0]
    checkpoints = Checkpoints(settings, mbs, n_steps, h)
    limit = settings.maximumDeflection
    solver.deflection_limit = 0.5 * body.radius if limit is None else float(limit)
    if not (np.isfinite(solver.deflection_limit) and solver.deflection_limit > 0):
        raise SettingsError(f"maximumDeflection must be finite and > 0 m, got {limit!r}")
    if hasattr(basis, "step_size"):
        basis.step_size = h

    if resume is None:
        start = 0
        problem = mbs.problem(basis.initial_active())
        q0, v0 = problem.initial_coordinates(t0, obj.initialModalCoordinates, obj.initialModalVelocities)
        state = solver.initial_state(problem, t0, q0, v0)
    else:
        start, problem, state = checkpoints.restore(resume, result, basis, t0)
    if solver.engine == "numba":
        from fncf_exu.solvers.kernels import warm_up
        warm_up()
    compiled = solver.engine == "numba" and getattr(basis, "measure", None) in (None, "modal")
    if compiled:
        times = t0 + h * np.arange(1, n_steps + 1)
        tables = _tabulate(mbs, times)         # loads and drive once, outside the timed loop
    wall_start = time.perf_counter()
    try:
        if compiled:
            _run_compiled(mbs, solver, basis, result, problem, state, times, tables, h, progress, wall_start,
                          start, checkpoints)
        else:
            _run_stepwise(mbs, solver, basis, result, problem, state, t0, h, n_steps, progress, wall_start,
                          start, checkpoints)
    except (SolverDivergenceError, LoadError) as err:
        result.info = _info(solver, basis, time.perf_counter() - wall_start)
        err.partial_result = result
        raise
    result.info = _info(solver, basis, time.perf_counter() - wall_start)
    result.info["resumed_from_step"] = start
    return result


def angular_velocity_z(problem, state):
    """ω_z of the body frame from (ρ, ρ̇): a₀ × ȧ₀ · e_z over the first column of A."""
    L = problem.body.spec.column_length
    rho, rho_d = state.q[problem.lay.rho], state.v[problem.lay.rho]
    return float(rho[0] * rho_d[1] - rho[1] * rho_d[0]) if L >= 2 else float("nan")


class Checkpoints:
    """Writes and reads the state of a run: the integrator state, the active set, the basis' memory and
    every record so far, in one .npz (written to a temporary name, then renamed)."""

    def __init__(self, settings, mbs, n_steps, h):
        every = settings.checkpointEvery
        if not (np.isfinite(every) and every >= 0):
            raise SettingsError(f"checkpointEvery must be finite and >= 0 s, got {every!r}")
        if every > 0 and not settings.checkpointFile:
            raise SettingsError("checkpointEvery > 0 needs settings.checkpointFile")
        self.path = settings.checkpointFile
        self.every_steps = max(1, int(round(every / h))) if every > 0 else None
        self.mbs, self.n_steps, self.h = mbs, n_steps, h
        self.last = 0

    def due(self, completed):
        return self.every_steps is not None and completed - self.last >= self.every_steps and completed < self.n_steps

    def save(self, completed, problem, state, result, basis):
        import json
        import os
        k = completed
        meta = {"n_steps": self.n_steps, "h": self.h, "modes": int(self.mbs.body.m), "form": self.mbs.form,
                "completed": k, "basis": basis.state() if hasattr(basis, "state") else {}}
        tmp = str(self.path) + ".tmp.npz"
        np.savez(tmp, q=state.q, v=state.v, a=state.a, acc=state.acc, lam=state.lam, active=problem.active_modes,
                 t=result.t[:k], delta=result.delta[:k], delta_dot=result.delta_dot[:k],
                 active_modes=result.active_modes[:k], constraint_residual=result.constraint_residual[:k],
                 selection_energy=(result.selection_energy[:k] if result.selection_energy is not None
                                   else np.zeros((0, self.mbs.body.m))), meta=json.dumps(meta))
        os.replace(tmp, self.path)
        self.last = k

    def restore(self, path, result, basis, t0):
        import json
        data = np.load(path)
        meta = json.loads(str(data["meta"]))
        mine = {"n_steps": self.n_steps, "modes": int(self.mbs.body.m), "form": self.mbs.form}
        for key, value in mine.items():
            if meta[key] != value:
                raise SettingsError(f"checkpoint {str(path)!r} has {key}={meta[key]!r}, this run has {value!r}")
        if not np.isclose(meta["h"], self.h, rtol=1e-12):
            raise SettingsError(f"checkpoint {str(path)!r} has step {meta['h']!r}, this run has {self.h!r}")
        k = int(meta["completed"])
        for name in ("t", "delta", "delta_dot", "active_modes", "constraint_residual"):
            getattr(result, name)[:k] = data[name]
        if data["selection_energy"].shape[0]:
            result.selection_energy = np.zeros_like(result.delta)
            result.selection_energy[:k] = data["selection_energy"]
        result.completed = k
        if hasattr(basis, "restore"):
            basis.restore(meta["basis"])
        problem = self.mbs.problem(data["active"])
        state = State(t0 + k * self.h, data["q"], data["v"], data["a"], data["acc"], data["lam"])
        self.last = k
        return k, problem, state


def _run_stepwise(mbs, solver, basis, result, problem, state, t0, h, n_steps, progress, wall_start, start,
                  checkpoints):
    """One Python-level step at a time (the numpy engine, the seed energy measure)."""
    report_every = max(1, n_steps // 20)
    for step in range(start + 1, n_steps + 1):
        state = solver.step(problem, state, h, step, t1=t0 + step * h)
        bound = float(np.abs(state.q[problem.lay.delta]) @ mbs.body.phi_max[problem.active_modes])
        if bound > solver.deflection_limit:
            raise solver._diverged(f"the deflection bound {bound:.3e} m exceeds maximumDeflection="
                                   f"{solver.deflection_limit:.3g} m: far outside the small-deformation range of a "
                                   f"linear modal body (running away?)", step, state.t, [], problem)
        _record(result, step - 1, problem, state)
        new_active = basis.select(state, problem, result, step - 1)
        if new_active is not problem.active_modes:
            problem, state = _change_active_set(mbs, problem, state, new_active, basis)
        if checkpoints.due(step):
            checkpoints.save(step, problem, state, result, basis)
        if progress and step % report_every == 0:
            progress(step, n_steps, state.t, time.perf_counter() - wall_start)
    result.final_state = (problem, state)


def _tabulate(mbs, times):
    """Load magnitudes (N, n_loads) and drive angles (N,) on the step grid; the first non-finite load
    ends the run there (the steps before it are still computed and kept)."""
    tables = [item.table(times) for item in mbs.loads]
    loads = np.concatenate(tables, axis=1) if tables else np.zeros((times.size, 0))
    owners = [(item, j) for item, table in zip(mbs.loads, tables) for j in range(table.shape[1])]
    bad = np.flatnonzero(~np.all(np.isfinite(loads), axis=1))
    error = None
    if bad.size:
        i = int(bad[0])
        j = int(np.flatnonzero(~np.isfinite(loads[i]))[0])
        item, local = owners[j]
        error = LoadError(f"{item.describe(local)} is not finite at t={float(times[i])!r}: {float(loads[i, j])!r}")
    theta = np.array([mbs.drive.angle(t) for t in times]) if mbs.drive else np.zeros(times.size)
    rates = np.array([[mbs.drive.angular_velocity(t), mbs.drive.angular_acceleration(t)] for t in times],
                     dtype=float).reshape(times.size, 2) if mbs.drive else np.zeros((times.size, 2))
    return SimpleNamespace(loads=loads, theta=theta, rates=rates, n_valid=int(bad[0]) if bad.size else times.size,
                           error=error)


_RULES = {None: 0, "predictive": 1, "seed": 2}


def _run_compiled(mbs, solver, basis, result, problem, state, times, tables, h, progress, wall_start, start,
                  checkpoints):
    """Stretches of steps in one compiled call; back in Python only where the basis may change its
    active set, where the iteration matrix needs refreshing, and for progress reports."""
    from fncf_exu.solvers import kernels
    n_steps = times.size
    result.t[:] = times
    if result.selection_energy is None:
        result.selection_energy = np.zeros_like(result.delta)
    q, v, a, acc, lam = (np.array(x, dtype=float) for x in (state.q, state.v, state.a, state.acc, state.lam))
    rule = _RULES[getattr(basis, "reactivation", None)]
    previous_total = result.modal_energy_total(start - 1) if start > 0 else np.inf
    selection = np.array([rule, getattr(basis, "threshold_abs", 0.0), getattr(basis, "threshold_rel", 0.0),
                          previous_total, getattr(basis, "hysteresis", 1.0), solver.newton.constraintTolerance,
                          solver.deflection_limit])
    dwell = getattr(basis, "dwell_until", np.zeros(mbs.body.m))
    chunk = max(1, n_steps // 20)
    if checkpoints.every_steps:
        chunk = min(chunk, checkpoints.every_steps)
    body = mbs.body
    i, fresh_needed = start, False
    n_run = tables.n_valid
    while i < n_run:
        Jinv, frame0, fresh = solver.compiled_matrix(problem, h, times[i], q, lam, fresh_needed)
        kd = problem.kernel_data()
        nt = solver.newton
        if solver.project:
            Pc, Pq, frame_p = solver.projection_columns(problem, times[i], q, fresh_needed)
        else:
            Pc, Pq, frame_p = np.zeros((1, 1)), np.zeros((1, 1)), 0.0
        ints = np.array([kd.d, kd.r, kd.L, kd.ma, kd.n_pin, kd.has_drive, kd.n_rigid, nt.maxIterations, fresh,
                         solver.project, solver.sweeps, solver.project_multipliers], dtype=np.int64)
        floats = np.array([h, (1 - solver.alpha_f) / (1 - solver.alpha_m), solver.beta, solver.beta_prime(h), 0.0,
                           frame0, nt.relativeTolerance, nt.absoluteTolerance, nt.modifiedNewtonContractivity,
                           solver.alpha_m, solver.alpha_f, solver.gamma, frame_p])
        stop = min(n_run, (i // chunk + 1) * chunk)
        status, i_ret, iterations, norms, selection[3] = kernels.integrate(
            q, v, a, acc, lam, kd.mass, kd.kdiag, problem.load_patterns, tables.loads, tables.theta, times, Jinv,
            kd.pairs, kd.px, kd.py, ints, floats, selection, problem.active_modes, body.omega, body.phi_max, dwell,
            problem.modal_patterns, body.mass_gamma_frame, result.delta, result.delta_dot, result.active_modes,
            result.constraint_residual, result.selection_energy, i, stop, Pc, Pq, tables.rates)
        solver.stats.newton_iterations += iterations
        fresh_needed = False
        if status in (kernels.DONE, kernels.SELECT):
            done = i_ret if status == kernels.DONE else i_ret + 1
            solver.stats.steps += done - i
            result.completed = done
            i = done
            if status == kernels.SELECT:
                now = State(times[i_ret], q, v, a, acc, lam)
                new_active = basis.select(now, problem, result, i_ret)
                if new_active is not problem.active_modes:
                    problem, now = _change_active_set(mbs, problem, now, new_active, basis)
                    q, v, a, acc, lam = (np.array(x, dtype=float) for x in (now.q, now.v, now.a, now.acc, now.lam))
            if checkpoints.due(i):
                checkpoints.save(i, problem, State(times[i - 1], q, v, a, acc, lam), result, basis)
            if progress and (i % chunk == 0 or i == n_steps):
                progress(i, n_steps, times[i - 1], time.perf_counter() - wall_start)
            continue
        solver.stats.steps += i_ret - i
        result.completed = i = i_ret
        if status == kernels.REFRESH or (status == kernels.NOT_CONVERGED and not fresh):
            fresh_needed = True
            continue
        if status == kernels.TOO_LARGE:
            what = (f"the deflection bound {norms[2]:.3e} m exceeds maximumDeflection={solver.deflection_limit:.3g} m: "
                    f"far outside the small-deformation range of a linear modal body (running away?)")
        elif status == kernels.CONSTRAINTS_VIOLATED:
            what = (f"converged increments but constraint residual {norms[1]:.3e} > newton.constraintTolerance="
                    f"{nt.constraintTolerance:g} (the solution is running away)")
        elif status == kernels.NOT_FINITE:
            what = "Newton increment is not finite"
        else:
            what = f"Newton did not converge in {nt.maxIterations} iterations"
        raise solver._diverged(what, i + 1, times[i], [tuple(norms)], problem)
    result.final_state = (problem, State(times[i - 1], q, v, a, acc, lam)) if i > 0 else None
    if tables.error is not None:
        raise tables.error


def _info(solver, basis, wall):
    s = solver.stats
    return {"wall_time_s": wall, "steps": s.steps, "newton_iterations": s.newton_iterations,
            "jacobian_updates": s.jacobian_updates, "factorizations": s.factorizations,
            "factorization_cache_hits": s.cache_hits, "projection_factorizations": s.projection_factorizations, "factorization_cache_size": len(solver.cache),
            **basis.summary()}


def _record(result, i, problem, state):
    lay = problem.lay
    result.t[i] = state.t
    result.delta[i, lay.active_modes] = state.q[lay.delta]
    result.delta_dot[i, lay.active_modes] = state.v[lay.delta]
    result.active_modes[i, lay.active_modes] = True
    result.constraint_residual[i] = state.constraint_residual
    result.completed = i + 1


def _change_active_set(mbs, problem, state, new_active, basis):
    """Carry the state to a new active set: dropped modes become exactly zero in every array (they
    leave the system), new ones start at the basis' restart values with γ = δ ρ consistent."""
    body = mbs.body
    old, new_problem = problem.lay, mbs.problem(new_active)
    new = new_problem.lay
    full = []
    for x in (state.q, state.v, state.a, state.acc):
        y = np.zeros(body.nq_full)
        y[old.full_index] = x
        full.append(y)
    q, v, a, acc = full
    started = np.setdiff1d(new.active_modes, old.active_modes, assume_unique=True)
    if started.size:
        delta, delta_dot = basis.restart_values(started)
        rho, rho_d, rho_dd = q[new.rho], v[new.rho], a[new.rho]
        d0 = body.d + body.r
        g0 = d0 + body.m + body.r * started[:, None] + np.arange(body.r)
        q[d0 + started], v[d0 + started] = delta, delta_dot
        q[g0] = np.outer(delta, rho)
        v[g0] = np.outer(delta_dot, rho) + np.outer(delta, rho_d)
        a[g0] = 2 * np.outer(delta_dot, rho_d) + np.outer(delta, rho_dd)     # δ̈ = 0
        acc[g0] = a[g0]
    # multipliers: [orthonormality, bilinear per mode, pin, drive]
    lam_full = np.zeros(old.n_orth + body.m * body.r + problem.n_pin + problem.n_drive)
    bil = lambda lay: old.n_orth + (body.r * lay.active_modes[:, None] + np.arange(body.r)).ravel()
    tail = lambda lay: old.n_orth + body.m * body.r + np.arange(problem.n_pin + problem.n_drive)
    index_old = np.concatenate([np.arange(old.n_orth), bil(old), tail(old)])
    index_new = np.concatenate([np.arange(new.n_orth), bil(new), tail(new)])
    lam_full[index_old] = state.lam
    idx = new.full_index
    return new_problem, State(state.t, q[idx], v[idx], a[idx], acc[idx], lam_full[index_new],
                              state.constraint_residual)


def print_progress(step, n_steps, t, wall):
    """A one-line terminal progress report."""
    rate = wall / step
    sys.stderr.write(f"\r  step {step}/{n_steps}  t={t:.4f} s  {1e3 * rate:.3f} ms/step  "
                     f"ETA {rate * (n_steps - step):.1f} s ")
    if step == n_steps:
        sys.stderr.write("\n")
    sys.stderr.flush()
