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
import functools
import sys
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from fncf_exu.solvers.basis import FixedBasis, VariableBasis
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


# ---- the system -------------------------------------------------------------------------------------
from fncf_exu.items.object_fncf import ObjectFNCF  # noqa: E402,F401
from fncf_exu.items.object_ground import ObjectGround  # noqa: E402
from fncf_exu.items.object_rigid_body import ObjectRigidBody, ObjectRigidBody2D  # noqa: E402,F401
from fncf_exu.items.object_mass_point import ObjectMassPoint, ObjectMassPoint2D  # noqa: E402,F401
from fncf_exu.items.pinned_reference import PinnedReference  # noqa: E402,F401
from fncf_exu.items.prescribed_rotation import PrescribedRotation  # noqa: E402,F401
from fncf_exu.items.load_body_nodal import LoadBodyNodal, LoadBodyNodalTable  # noqa: E402,F401
from fncf_exu.items.load_body_external import LoadBodyExternal  # noqa: E402,F401
from fncf_exu.items.sensors import SensorNodeDeflection  # noqa: E402,F401
from fncf_exu.system.assembly import Assembler, FullProblem, check_function_values  # noqa: E402

BODY_KINDS = ("fncf", "rigid", "point", "ground")


class MainSystem:
    """A multibody system in Exudyn's words (``mbs``): objects (bodies, joints, connectors), markers, loads,
    sensors. ``Assemble`` assigns coordinate and multiplier ranges and sums the items' contributions; any
    later ``Add*`` invalidates what was assembled (and every problem and factorisation cached from it).
    """

    def __init__(self):
        self.objects, self.markers, self.loads, self.sensors = [], [], [], []
        self.version = 0
        self._assembled = None
        self._problems = OrderedDict()
        self.sensor_data = {}

    # ---- adding items ----------------------------------------------------------------------------
    def _changed(self):
        self.version += 1
        self._assembled = None
        self._problems = OrderedDict()

    def AddObject(self, item):
        """Add a body, joint or connector; returns its object number."""
        if isinstance(item, (type, type(None))) or not hasattr(item, "assemble"):
            raise SettingsError(f"AddObject expects a body, joint or connector item, got {type(item).__name__}")
        self._changed()
        self.objects.append(item)
        return len(self.objects) - 1

    AddConstraint = AddObject          # joints and drives are objects, as in Exudyn

    def AddMarker(self, item):
        if not hasattr(item, "position"):
            raise SettingsError(f"AddMarker expects a marker item, got {type(item).__name__}")
        self._changed()
        self.markers.append(item)
        return len(self.markers) - 1

    def AddLoad(self, item):
        if not hasattr(item, "assemble"):
            raise SettingsError(f"AddLoad expects a load item, got {type(item).__name__}")
        if hasattr(item, "check"):
            item.check(self)
        self._changed()
        self.loads.append(item)
        return len(self.loads) - 1

    def AddSensor(self, item):
        if not hasattr(item, "evaluate"):
            raise SettingsError(f"AddSensor expects a sensor item, got {type(item).__name__}")
        item.check(self)
        self._changed()
        self.sensors.append(item)
        return len(self.sensors) - 1

    # ---- lookups for items -----------------------------------------------------------------------
    def object_of(self, number, referrer=None):
        """The body with object number ``number``."""
        ok = isinstance(number, (int, np.integer)) and 0 <= number < len(self.objects)
        item = self.objects[number] if ok else None
        if item is None or getattr(item, "kind", None) not in BODY_KINDS:
            what = f"{type(referrer).__name__} refers to" if referrer is not None else "reference to"
            raise SettingsError(f"{what} body {number!r}, which is not a body of this system "
                                f"(bodies: {[i for i, o in enumerate(self.objects) if getattr(o, 'kind', None) in BODY_KINDS]})")
        return item

    def marker_of(self, number, referrer=None):
        if not (isinstance(number, (int, np.integer)) and 0 <= number < len(self.markers)):
            raise SettingsError(f"{type(referrer).__name__} refers to marker {number!r}; the system has markers "
                                f"0..{len(self.markers) - 1}")
        return self.markers[number]

    def item_of(self, number, referrer=None):
        if not (isinstance(number, (int, np.integer)) and 0 <= number < len(self.objects)):
            raise SettingsError(f"{type(referrer).__name__} refers to object {number!r}; the system has objects "
                                f"0..{len(self.objects) - 1}")
        return self.objects[number]

    def item_number(self, item):
        for group in (self.objects, self.loads, self.markers, self.sensors):
            for i, x in enumerate(group):
                if x is item:
                    return i
        return -1

    def coordinate_index(self, body):
        return self._ranges[body]

    def initial_value(self, a, b=None):
        """An affine map's value (or two maps' dot product) at the initial coordinates."""
        x = a.value(self._q0)
        return x if b is None else float(x @ b.value(self._q0))

    def claim_rotation(self, body, item):
        if body in self._rotation_claims:
            raise SettingsError(f"body {body} has two drives on its rotation: {type(self._rotation_claims[body]).__name__}"
                                f" and {type(item).__name__}")
        self._rotation_claims[body] = item

    def claim_coordinates(self, cols, item):
        for c in np.asarray(cols).tolist():
            if c in self._coordinate_claims and getattr(item, "offsetUserFunction", None) is not None:
                raise SettingsError(f"coordinate {c} is prescribed twice ({type(item).__name__})")
            self._coordinate_claims.setdefault(c, item)

    # ---- assembly -----------------------------------------------------------------------------------
    @property
    def body(self):
        """The FNCF body whose modal basis a basis selection works on (the first FNCF body)."""
        return None if self._assembled is None else self._assembled.basis_fncf

    @property
    def drive(self):
        """The drive (angle(t), …) of the basis body's PrescribedRotation, if any."""
        if self._assembled is None:
            return None
        return _frame_motion(self)[1]

    @property
    def form(self):
        return None if self.body is None else self.body.form

    def Assemble(self):
        bodies = [i for i, o in enumerate(self.objects) if getattr(o, "kind", None) in BODY_KINDS]
        if not [i for i in bodies if self.objects[i].kind != "ground"]:
            raise SettingsError("the system has no body with mass; add one with mbs.AddObject(...)")
        planar = self._planar_scene()
        for i in bodies:
            self.objects[i].resolve(planar)
        ranges, n = {}, 0
        for i in bodies:
            k = self.objects[i].n_coordinates
            ranges[i] = np.arange(n, n + k)
            n += k
        self._ranges = ranges
        self._rotation_claims, self._coordinate_claims = {}, {}
        self._q0, self._v0 = np.zeros(n), np.zeros(n)
        for i in bodies:
            self._q0[ranges[i]], self._v0[ranges[i]] = self.objects[i].initial_coordinates()
        asm = Assembler(n)
        for i in bodies:
            self.objects[i].assemble(asm, ranges[i])
        for i, item in enumerate(self.objects):
            if i not in ranges:
                item.assemble(self, asm)
        for item in self.loads:
            item.assemble(self, asm)
        full = FullProblem(asm, None)
        for i in bodies:
            if self.objects[i].kind == "fncf" and not np.any(full.mass[np.ix_(ranges[i], ranges[i])]):
                raise SettingsError(f"body {i} has no mass")
        fncf = [i for i in bodies if self.objects[i].kind == "fncf"]
        self.basis_body = fncf[0] if fncf else None
        self.full, self.asm = full, asm
        self.modal_loads = asm.modal_loads
        for marker in self.markers:
            marker.position(self)          # every marker must name an existing body and point
        for s in self.sensors:
            s.check(self)
        self._check_redundant(full)
        self._problems = OrderedDict()
        self._assembled = SimpleNamespace(version=self.version, basis_fncf=self.objects[fncf[0]].body if fncf else None,
                                          planar=planar)
        self._equivariance(bodies)
        self._load_values_t = None
        return self

    def _planar_scene(self):
        dims = {getattr(o, "dim", None) for o in self.objects if getattr(o, "kind", None) in ("rigid", "point")}
        forms = {getattr(o, "form", "auto") for o in self.objects if getattr(o, "kind", None) == "fncf"}
        spatial = (3 in dims) or ("3d" in forms) or any(getattr(o, "dimension", 2) == 3 for o in self.objects)
        if spatial and ("planar" in forms or "compact" in forms):
            raise SettingsError("a planar FNCF form (compact/planar) cannot live in a 3D scene; use form='3d'")
        return not spatial

    def _check_redundant(self, full):
        """An overconstrained system has a rank-deficient C_q at the initial state: name its redundant rows."""
        if full.nc == 0:
            return
        F = np.array([f.value(0.0) if f.value is not None else 0.0 for f in full.functions])
        arrays = full.reduced(np.arange(full.nq), np.arange(full.nc))
        C = arrays.constraint_jacobian(F, self._q0)
        s = np.linalg.svd(C, compute_uv=False)
        tol = 1e-10 * max(1.0, s[0])
        rank = int(np.sum(s > tol))
        if rank < full.nc:
            redundant, basis_rows = [], []
            for row in range(full.nc):
                trial = C[basis_rows + [row]]
                if np.linalg.matrix_rank(trial, tol) > len(basis_rows):
                    basis_rows.append(row)
                else:
                    redundant.append(row)
            owners = sorted({type(full.row_owner[r]).__name__ + f" {self.item_number(full.row_owner[r])}"
                             for r in redundant})
            raise SettingsError(f"overconstrained system: constraint rows {redundant} are redundant "
                                f"(C_q has rank {rank} for {full.nc} rows; from {', '.join(owners)})")

    def _equivariance(self, bodies):
        """The frame-rotation reuse of one factorisation is exact only for a single planar body whose every
        joint and load turns with its frame (pin at the reference point, drive, body-frame loads)."""
        self.rotation = None
        movable = [i for i in bodies if self.objects[i].kind != "ground"]
        if len(movable) != 1 or self.objects[movable[0]].kind not in ("fncf",):
            return
        items = [o for i, o in enumerate(self.objects) if i not in self._ranges] + self.loads
        if not all(getattr(o, "equivariant", False) for o in items):
            return
        b = movable[0]
        obj, idx = self.objects[b], self._ranges[b]
        xs = list(idx[obj.rotating_pairs()])
        rows = list(obj.rotating_rows()) + [r for o in items if hasattr(o, "rotating_rows") for r in o.rotating_rows()]
        rho = idx[obj.rotation_index()]
        self.rotation = SimpleNamespace(coords=np.array(xs, dtype=np.int64), rows=np.array(rows, dtype=np.int64),
                                        cos=int(rho[0]), sin=int(rho[1]))

    def _require_assembled(self):
        if self._assembled is None or self._assembled.version != self.version:
            self.Assemble()

    # ---- problems on active sets ------------------------------------------------------------------
    def problem(self, active_modes):
        """The equations on one active set of the basis body; cached (bounded) until the system changes."""
        self._require_assembled()
        key = None if active_modes is None else tuple(int(k) for k in active_modes)
        cache = self._problems
        problem = cache.get(key)
        if problem is None:
            problem = cache[key] = Problem(self, active_modes)
            while len(cache) > 64:
                cache.popitem(last=False)
        cache.move_to_end(key)
        return problem

    def function_values(self, t):
        """Every time function at t, once per t for all active sets (a row of the run's table when t is a
        step time of the run in progress)."""
        if self._load_values_t != t:
            table = getattr(self, "_run_table", None)
            row = None
            if table is not None:
                times, values = table
                i = int(np.searchsorted(times, t))
                if i < times.size and times[i] == t:
                    row = values[i]
            self._load_values = row if row is not None else \
                np.array([f.value(t) for f in self.full.functions], dtype=float)
            self._load_values_t = t
        return self._load_values

    def function_rates(self, t):
        return np.array([f.d1(t) for f in self.full.functions])

    def function_accelerations(self, t):
        return np.array([f.d2(t) for f in self.full.functions])

    def tabulate(self, times):
        owners = {}
        return check_function_values(self.full.functions, times, owners)

    def tabulate_derivatives(self, times, n_valid):
        """(F', F'') on the step grid for the time functions in constraints (loads need none)."""
        full = self.full
        rates = np.zeros((len(times), len(full.functions)))
        accelerations = np.zeros_like(rates)
        for fn in np.unique(np.concatenate([full.c_lin["fn"], full.c_const["fn"]])).astype(int):
            if fn == 0:
                continue
            f = full.functions[fn]
            rates[:n_valid, fn] = f.rates(times[:n_valid])
            accelerations[:n_valid, fn] = f.accelerations(times[:n_valid])
        return rates, accelerations

    def constant_load(self):
        qc = self.full.q_const
        Q = np.zeros(self.full.nq)
        np.add.at(Q, qc["row"][qc["fn"] == 0], qc["coef"][qc["fn"] == 0])
        return Q

    def initial_q_full(self):
        return self._q0

    def GetSensorStoredData(self, sensor):
        """[t, values…] rows of a sensor (its number, or the item) after ``SolveDynamic`` (Exudyn's layout)."""
        if isinstance(sensor, (int, np.integer)):
            if not 0 <= sensor < len(self.sensors):
                raise SettingsError(f"sensor number {sensor!r} is not in 0..{len(self.sensors) - 1}")
            sensor = self.sensors[sensor]
        if sensor not in self.sensor_data:
            raise SettingsError(f"sensor {sensor!r} has no stored data: run SolveDynamic first")
        return self.sensor_data[sensor]


class Problem:
    """The system's equations on one active set of its basis body, in the integrator's protocol."""

    def __init__(self, mbs, active_modes):
        full = mbs.full
        self.mbs = mbs
        keep_q, keep_c = np.arange(full.nq), np.arange(full.nc)
        self.body = body = mbs.body
        if body is not None:
            b = mbs.basis_body
            obj = mbs.objects[b]
            lay = body.layout(active_modes)
            full_lay = body.layout(None)
            start = mbs.coordinate_index(b)[0]
            drop_q = np.setdiff1d(full_lay.full_index, lay.full_index) + start
            drop_modes = np.setdiff1d(np.arange(body.m), lay.active_modes)
            drop_c = obj.rows[full_lay.n_orth + (body.r * drop_modes[:, None] + np.arange(body.r)).ravel()]
            keep_q, keep_c = np.setdiff1d(keep_q, drop_q), np.setdiff1d(keep_c, drop_c)
            self.lay = _shifted(lay, start)
            self.active_modes = lay.active_modes
            self.body_slice = slice(start, start + lay.nq)
        else:
            self.lay, self.active_modes = None, np.zeros(0, dtype=int)
        self.arrays = A = full.reduced(keep_q, keep_c)
        self.key = (id(mbs), mbs.version, tuple(self.active_modes))
        self.mass, self.damping, self.stiffness = A.mass, A.damping, A.stiffness
        self.nq, self.nc = A.nq, A.nc
        group = np.zeros(full.nq, dtype=np.int64)
        for i, o in enumerate(mbs.objects):
            if getattr(o, "kind", None) == "fncf":
                group[mbs.coordinate_index(i)[o.flexible_index()]] = 1
        self.group = np.ascontiguousarray(group[keep_q])
        self.n_rigid = int(np.sum(self.group == 0))
        rot = mbs.rotation
        if rot is not None:
            px_full = np.concatenate([rot.coords, full.nq + rot.rows])
            pos = np.concatenate([A.qmap, np.where(A.cmap >= 0, A.nq + A.cmap, -1)])
            px = pos[px_full]
            keep = px >= 0
            self._px = np.ascontiguousarray(px[keep]).astype(np.int64)
            full_y = np.concatenate([rot.coords + 1, full.nq + rot.rows + 1])
            self._py = np.ascontiguousarray(pos[full_y][keep]).astype(np.int64)
            self._rot = (int(A.qmap[rot.cos]), int(A.qmap[rot.sin]))
        else:
            self._px = self._py = np.zeros(0, dtype=np.int64)
            self._rot = (-1, -1)
        # the frame's rotation is free (no PrescribedRotation): generalizedAlpha.corotationalFrame applies; driven
        # (one PrescribedRotation): generalizedAlpha.corotationalDrive, W = θ̇ from the drive's cos/sin functions
        self.free_frame = rot is not None and _frame_motion(mbs)[1] is None
        item = _drive_item(mbs)
        self.driven_frame = rot is not None and item is not None and hasattr(item, "function_indices")
        self.drive_functions = tuple(int(f) for f in item.function_indices) if self.driven_frame else (-1, -1)

    def corotational_ints(self, alpha_settings):
        """[mode, cos θ function, sin θ function] of the compiled loop (kernels.integrate): mode 0 the landed
        step, 1 a free frame (W its spin), 2 a driven frame (W = θ̇)."""
        mode = (1 if alpha_settings.corotationalFrame and self.free_frame else
                2 if alpha_settings.corotationalDrive and self.driven_frame else 0)
        return [mode, *self.drive_functions]

    def drive_rate(self, t):
        """θ̇(t) of the driven frame as the compiled loop forms it: cos θ (sin θ)' − sin θ (cos θ)'."""
        functions = self.mbs.full.functions
        c, s = functions[self.drive_functions[0]], functions[self.drive_functions[1]]
        return c.value(t) * s.d1(t) - s.value(t) * c.d1(t)

    # ---- the protocol of fncf_exu.solvers.generalized_alpha ---------------------------------------
    def F(self, t):
        return self.mbs.function_values(t)

    def residual(self, t, q, a, lam, v=None):
        A, F = self.arrays, self.F(t)
        r = self.mass @ a + self.stiffness @ q - A.loads(F, q) + A.constraint_jacobian_T_times(F, q, lam)
        if v is not None and A.d_coo[0].size:
            r += self.damping @ v
        return r

    def constraints(self, t, q):
        return self.arrays.constraints(self.F(t), q)

    def jacobians(self, t, q, lam):
        """(K_t, C_q): K_t = ∂(K q + C_qᵀ λ − Q)/∂q (the damping matrix is separate)."""
        A, F = self.arrays, self.F(t)
        Kt = self.stiffness + A.constraint_hessian(lam) - A.load_jacobian(F)
        return Kt, A.constraint_jacobian(F, q)

    def acceleration_constraint_term(self, t, q, v):
        m = self.mbs
        return self.arrays.acceleration_term(m.function_rates(t), m.function_accelerations(t), q, v)

    def velocity_constraint_term(self, t, q):
        return self.arrays.constraint_rate(self.mbs.function_rates(t), q)

    def frame_angle(self, q):
        c, s = self._rot
        return float(np.arctan2(np.real(q[s]), np.real(q[c]))) if c >= 0 else 0.0

    def rotate(self, x, phi):
        if phi == 0.0 or self._px.size == 0:
            return x
        c, s = np.cos(phi), np.sin(phi)
        out = x.copy()
        xa, ya = x[self._px], x[self._py]
        out[self._px] = c * xa - s * ya
        out[self._py] = s * xa + c * ya
        return out

    def full_problem(self):
        return self.mbs.problem(None)

    @property
    def unknown_index(self):
        """Positions of this set's [q; λ] inside the full set's [q; λ]."""
        A = self.arrays
        return np.concatenate([A.keep_q, self.mbs.full.nq + A.keep_c])

    def kernel_data(self):
        """The tuple of arrays :mod:`fncf_exu.solvers.kernels` evaluates."""
        kd = getattr(self, "_kernel_data", None)
        if kd is None:
            from fncf_exu.solvers.kernels import load_union
            A = self.arrays
            cq, cl, cc, ql, qc = A.c_quad, A.c_lin, A.c_const, A.q_lin, A.q_const
            c = np.ascontiguousarray
            kd = self._kernel_data = (
                c(self.mass), *(c(x) for x in A.k_coo), *(c(x) for x in A.d_coo),
                c(cq["row"]), c(cq["j"]), c(cq["k"]), c(cq["coef"]), c(cl["row"]), c(cl["j"]), c(cl["coef"]),
                c(cl["fn"]), c(cc["row"]), c(cc["coef"]), c(cc["fn"]), c(ql["row"]), c(ql["j"]), c(ql["coef"]),
                A.q_lin_ptr, c(qc["row"]), c(qc["coef"]), A.q_const_ptr,
                *load_union(c(ql["row"], dtype=np.int64), c(ql["j"], dtype=np.int64), self.nq))
        return kd

    def initial_coordinates(self, t=None):
        """(q, v) of this active set from the bodies' initial states (inactive modes start at zero)."""
        m = self.mbs
        return m._q0[self.arrays.keep_q].copy(), m._v0[self.arrays.keep_q].copy()

    # ---- what the variable basis asks -------------------------------------------------------------
    @property
    def modal_patterns(self):
        """(n_fn, m): φ_kᵀ f̄ of every body-frame load on the basis body per unit magnitude, every mode."""
        mp = getattr(self.mbs, "_modal_patterns", None)
        if mp is None or mp.shape[0] != len(self.mbs.full.functions):
            m = 0 if self.body is None else self.body.m
            mp = np.zeros((len(self.mbs.full.functions), m))
            for b, fn, pattern in self.mbs.modal_loads:
                if b == self.mbs.basis_body:
                    mp[fn] += pattern
            self.mbs._modal_patterns = mp
        return mp

    def modal_load(self, t, state):
        """f_k for every mode (m,): φ_kᵀ f̄ of the body-frame loads minus the inertia of the frame's
        acceleration, ρᵀ M_{γ_k, frame} q̈_frame. Quasi-statically δ_k = f_k / ω_k²."""
        body, lay = self.body, self.lay
        f = self.F(t) @ self.modal_patterns
        if state is None:
            return f
        rho = state.q[lay.rho]
        frame = np.concatenate([lay.t, lay.rho])
        inertia = (body.mass_gamma_frame @ state.a[frame]).reshape(body.m, body.r) @ rho
        return f - inertia

    def modal_load_rate(self, t, t_previous):
        """ḟ_k of the external loads by a backward difference (zero at the first step)."""
        if t_previous is None:
            return np.zeros(self.body.m)
        now = self.F(t) @ self.modal_patterns
        before = np.array([f.value(t_previous) for f in self.mbs.full.functions]) @ self.modal_patterns
        return (now - before) / (t - t_previous)

    def coordinate_energy(self, q, v):
        lay = self.body.layout(self.active_modes)
        return self.body.coordinate_energy(lay, q[self.body_slice], v[self.body_slice])

    def basis_data(self, dwell, modal_loads):
        """The ``basis`` tuple of :func:`fncf_exu.solvers.kernels.integrate` (cached: ``dwell`` is updated in place;
        ``modal_loads``: the run's table of φ_kᵀ f̄, (n_steps, m))."""
        cached = getattr(self, "_basis_data", None)
        if cached is not None and cached[5] is dwell and cached[6] is modal_loads:
            return cached
        self._basis_data = self._make_basis_data(dwell, modal_loads)
        return self._basis_data

    def _make_basis_data(self, dwell, modal_loads):
        i64 = np.int64
        if self.body is None:
            e = np.zeros(0, dtype=i64)
            return (e, e, e, e, np.zeros(0), np.zeros(0), np.zeros((1, 0)), np.zeros((0, 0)))
        lay, body = self.lay, self.body
        return (np.ascontiguousarray(self.active_modes, dtype=i64), lay.delta.astype(i64), lay.rho.astype(i64),
                np.concatenate([lay.t, lay.rho]).astype(i64), body.omega, dwell, modal_loads, _inertia_t(body))

    def bound_data(self, limits):
        """The ``bound`` tuple of :func:`fncf_exu.solvers.kernels.integrate`: every FNCF body's δ positions
        with max|φ_k| / its deflection limit."""
        key = tuple(sorted(limits.items()))
        cached = getattr(self, "_bound_data", None)
        if cached is not None and cached[0] == key:
            return cached[1]
        self._bound_data = (key, self._make_bound_data(limits))
        return self._bound_data[1]

    def _make_bound_data(self, limits):
        pos, w, owner = [], [], []
        qmap = self.arrays.qmap
        for n, (i, o) in enumerate((i, o) for i, o in enumerate(self.mbs.objects) if getattr(o, "kind", None) == "fncf"):
            full_lay = o.body.layout(None)
            p = qmap[self.mbs.coordinate_index(i)[full_lay.delta]]
            keep = p >= 0
            pos.append(p[keep])
            w.append(o.body.phi_max[keep] / limits[i])
            owner.append(np.full(int(keep.sum()), n))
        if not pos:
            return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0, dtype=np.int64)
        return (np.concatenate(pos).astype(np.int64), np.concatenate(w),
                np.concatenate(owner).astype(np.int64))


def _inertia_t(body):
    """M_γ,frame (m·r, frame) as (r · frame, m): the layout of kernels.predicted_energy."""
    return np.ascontiguousarray(body.mass_gamma_frame.reshape(body.m, -1).T)


def _shifted(lay, start):
    """The basis body's layout with its indices placed in the system's reduced vector."""
    out = SimpleNamespace(**{k: v for k, v in vars(lay).items()})
    for name in ("t", "rho", "delta", "gamma"):
        setattr(out, name, getattr(lay, name) + start)
    out.body_layout = lay
    return out


# ---- results and the solve ----------------------------------------------------------------------
class Result:
    """Per-step records of a run; arrays are cut to the steps actually completed.

    The loop stores t, the basis body's δ, δ̇ and active set, the constraint residual, and only the
    coordinates and multipliers that the sensors need; sensor values are derived in :meth:`arrays`.
    """

    def __init__(self, n_steps, mbs):
        self.mbs = mbs
        body = mbs.body
        m = 0 if body is None else body.m
        self.body = body
        self.t = np.full(n_steps, np.nan)
        self.delta = np.zeros((n_steps, m))
        self.delta_dot = np.zeros((n_steps, m))
        self.active_modes = np.zeros((n_steps, m), dtype=bool)
        self.selection_energy = None              # per-mode energy the basis selected on, if any
        self.constraint_residual = np.full(n_steps, np.nan)
        q_idx, lam_idx = [np.zeros(0, dtype=int)], [np.zeros(0, dtype=int)]
        for sensor in mbs.sensors:
            qi, li = sensor.needs(mbs)
            q_idx.append(np.asarray(qi, dtype=int))
            lam_idx.append(np.asarray(li, dtype=int))
        self.q_index = np.unique(np.concatenate(q_idx)).astype(np.int64)
        self.lam_index = np.unique(np.concatenate(lam_idx)).astype(np.int64)
        self.rec_q = np.zeros((n_steps, self.q_index.size))
        self.rec_v = np.zeros((n_steps, self.q_index.size))
        self.rec_lam = np.zeros((n_steps, self.lam_index.size))
        self.completed = 0
        self.info = {}
        self.kernel_load_s = 0.0                  # numba cache loads inside a run: a cost of the process, not the run

    def modal_energy_total(self, i):
        """Σ_k ½ δ̇_k² + ½ ω_k² δ_k² at recorded step i."""
        return float(np.sum(0.5 * self.delta_dot[i] ** 2 + 0.5 * (self.body.omega * self.delta[i]) ** 2))

    def records(self):
        """The recorded state in full numbering (zeros where nothing was recorded)."""
        k, full = self.completed, self.mbs.full
        q, v, lam = np.zeros((k, full.nq)), np.zeros((k, full.nq)), np.zeros((k, full.nc))
        q[:, self.q_index], v[:, self.q_index] = self.rec_q[:k], self.rec_v[:k]
        lam[:, self.lam_index] = self.rec_lam[:k]
        return SimpleNamespace(t=self.t[:k], q=q, v=v, lam=lam, delta=self.delta[:k], delta_dot=self.delta_dot[:k])

    def sensor_values(self):
        """{sensor: (k, components)} for every sensor of the system."""
        rec = self.records()
        return {s: np.asarray(s.evaluate(self.mbs, rec)) for s in self.mbs.sensors}

    def arrays(self):
        k = self.completed
        delta, delta_dot = self.delta[:k], self.delta_dot[:k]
        values = self.sensor_values()
        deflections = [values[s] for s in self.mbs.sensors if isinstance(s, SensorNodeDeflection)]
        sensors = np.stack(deflections, axis=1) if deflections else np.zeros((k, 0, 2))
        omega = self.body.omega if self.body is not None else np.zeros(0)
        modal = 0.5 * delta_dot ** 2 + 0.5 * (omega * delta) ** 2
        energy = modal if self.selection_energy is None else self.selection_energy[:k]
        active = self.active_modes[:k]
        out = {"t": self.t[:k], "sensor_values": sensors, "active_modes": active,
               "n_active": active.sum(axis=1), "mode_energy": energy, "flexible_energy": modal.sum(axis=1),
               "constraint_residual": self.constraint_residual[:k]}
        for i, s in enumerate(self.mbs.sensors):
            out[f"sensor_{getattr(s, 'name', None) or i}"] = values[s]
        return out

    def store_sensors(self):
        for s, value in self.sensor_values().items():
            self.mbs.sensor_data[s] = np.column_stack([self.t[:self.completed], value])


def _check_initial_state(mbs, problem, t0, q0, tolerance=1e-8):
    """The bodies' initial positions must satisfy the constraints (the solver corrects round-off, not a
    misplaced body): name the rows and their items."""
    c = np.abs(problem.constraints(t0, q0))
    bad = np.flatnonzero(c > tolerance)
    if bad.size:
        rows = problem.arrays.keep_c[bad]
        owners = sorted({f"{type(mbs.full.row_owner[r]).__name__} {mbs.item_number(mbs.full.row_owner[r])}"
                         for r in rows})
        raise SettingsError(f"the initial state violates constraint rows {rows.tolist()[:8]} by up to "
                            f"{float(c.max()):.3g} at t={t0!r} ({', '.join(owners)}): place the bodies "
                            f"(referencePosition, referenceRotation) where their joints hold")


def _frame_derivatives(spec, theta):
    """(dρ/dθ, d²ρ/dθ²) of a rotation by θ about z, in the form's ρ."""
    from fncf_exu.items.object_fncf import _rotation_rate
    c, s = np.cos(theta), np.sin(theta)
    if spec.name == "compact":
        return np.array([-s, c]), np.array([-c, -s])
    d2 = np.zeros((spec.d, spec.d))
    d2[:2, :2] = [[-c, s], [-s, -c]]
    return _rotation_rate(spec, theta), d2.flatten(order="F")


def _drive_item(mbs):
    """The PrescribedRotation of the basis body, or None."""
    b = mbs.basis_body
    drives = [o for o in mbs.objects if isinstance(o, PrescribedRotation) and o.body == b]
    return drives[0] if drives else None


def _frame_motion(mbs):
    """(pin, drive) items of the basis body; both are needed for a static equilibrium of a spinning body."""
    b = mbs.basis_body
    pins = [o for o in mbs.objects if isinstance(o, PinnedReference) and o.body == b]
    drives = [o for o in mbs.objects if isinstance(o, PrescribedRotation) and o.body == b]
    return (pins[0] if pins else None), (drives[0].drive if drives else None)


def _static_modal_coordinates(problem, t):
    """δ of the steady state in the body frame at time t: δ̇ = δ̈ = 0, the frame at θ(t) turning at
    ω(t), ω̇(t). With γ = δ ρ the equations projected on the deformation (virtual δδ_k with δγ_k = ρ δδ_k,
    which the bilinear multipliers do no work on) are linear in δ:
    Eᵀ (M (a₀ + A δ) + K E δ − Q(t, q₀)) = 0, E = ∂q/∂δ, A = ∂q̈/∂δ (no damping force: δ̇ = 0)."""
    mbs, body, lay = problem.mbs, problem.body, problem.lay
    _, drive = _frame_motion(mbs)
    theta, w, dw = float(drive.angle(t)), float(drive.angular_velocity(t)), float(drive.angular_acceleration(t))
    rho = body.spec.rho_of_angle(theta)
    rho_1, rho_2 = _frame_derivatives(body.spec, theta)
    rho_dd = dw * rho_1 + w * w * rho_2
    ma, r, nq = lay.ma, body.r, problem.nq
    E = np.zeros((nq, ma))
    A = np.zeros((nq, ma))
    E[lay.delta, np.arange(ma)] = 1.0
    gamma = lay.gamma.reshape(ma, r)
    for k in range(ma):
        E[gamma[k], k] = rho
        A[gamma[k], k] = rho_dd
    a0 = np.zeros(nq)
    a0[lay.rho] = rho_dd
    q0, _ = problem.initial_coordinates(t)
    q0[lay.rho], q0[lay.delta], q0[lay.gamma] = rho, 0.0, 0.0
    S = E.T @ (problem.mass @ A + problem.stiffness @ E)
    b = E.T @ (problem.arrays.loads(problem.F(t), q0) - problem.stiffness @ q0 - problem.mass @ a0)
    return np.linalg.solve(S, b)


def SolveStatic(mbs, simulationSettings=None, quasiStaticVelocities=False):
    """Equilibrium of ``mbs`` at ``timeIntegration.startTime`` under the loads and the spin at that time.

    The deformation of the FNCF body is the steady state in its frame (δ̇ = δ̈ = 0) of the frame's
    prescribed motion θ(t₀), ω(t₀), ω̇(t₀): K δ = Φᵀ f(t₀) plus the spin terms. Like Exudyn's ``SolveStatic``
    it becomes the system's initial state: the body's ``initialModalCoordinates`` are set (which changes the
    system: what was assembled is rebuilt), so a following ``SolveDynamic`` starts there with consistent
    accelerations. ``quasiStaticVelocities`` also sets δ̇(t₀) to the rate of the quasi-static solution
    (central difference of the loads), else δ̇(t₀) = 0. Needs the body's reference point pinned and its
    rotation prescribed. Returns a one-record :class:`Result`.
    """
    settings = simulationSettings or SimulationSettings()
    ti = settings.timeIntegration
    ti.validate()
    mbs._require_assembled()
    pin, drive = _frame_motion(mbs)
    if mbs.body is None or pin is None or drive is None:
        raise SettingsError("SolveStatic needs an FNCF body with a PinnedReference and a PrescribedRotation: a free "
                            "or freely turning body under loads has no static equilibrium")
    t0 = float(ti.startTime)
    problem = mbs.problem(None)
    delta = _static_modal_coordinates(problem, t0)
    if not np.all(np.isfinite(delta)):
        raise SolverDivergenceError(f"static equilibrium is not finite at t={t0!r} (a load is not finite, or the "
                                    f"spin reaches a critical speed)", step=0, time=t0)
    delta_dot = np.zeros_like(delta)
    if quasiStaticVelocities:
        eps = 1e-6 * ti.stepSize
        delta_dot = (_static_modal_coordinates(problem, t0 + eps)
                     - _static_modal_coordinates(problem, t0 - eps)) / (2 * eps)
    mbs._load_values_t = None               # the probes above must not stay cached
    obj = mbs.objects[mbs.basis_body]
    obj.initialModalCoordinates, obj.initialModalVelocities = delta, delta_dot
    mbs._changed()
    mbs.Assemble()
    result = Result(1, mbs)
    result.t[0] = t0
    result.delta[0], result.delta_dot[0] = delta, delta_dot
    result.active_modes[0] = True
    problem = mbs.problem(None)
    q0, _ = problem.initial_coordinates(t0)
    result.constraint_residual[0] = float(np.max(np.abs(problem.constraints(t0, q0))))
    result.completed = 1
    result.info = {"static_residual": float(np.max(np.abs(_static_residual(problem, t0, q0, delta))))}
    return result


def _static_residual(problem, t, q, delta):
    """Eᵀ-projected residual of the steady state (a check; ~round-off)."""
    lay, body = problem.lay, problem.body
    _, drive = _frame_motion(problem.mbs)
    w, dw = float(drive.angular_velocity(t)), float(drive.angular_acceleration(t))
    rho_1, rho_2 = _frame_derivatives(body.spec, float(drive.angle(t)))
    rho_dd = dw * rho_1 + w * w * rho_2
    a = np.zeros(problem.nq)
    a[lay.rho] = rho_dd
    a[lay.gamma] = np.outer(delta, rho_dd).ravel()
    r = problem.mass @ a + problem.stiffness @ q - problem.arrays.loads(problem.F(t), q)
    rho = q[lay.rho]
    return r[lay.delta] + r[lay.gamma].reshape(lay.ma, body.r) @ rho


def SolveDynamic(mbs, simulationSettings=None, basis=None, progress=None, resume=None):
    """Integrate ``mbs`` with index-3 generalized-α. Returns a :class:`Result`.

    On a solver failure or a non-finite load, the raised error carries ``partial_result``. With
    ``settings.checkpointEvery`` > 0 the state and the records so far go to ``settings.checkpointFile``
    every that many seconds of simulated time; ``resume`` (such a file) continues a run from it.
    """
    run = _prepare_run(mbs, simulationSettings, basis, resume)
    solver, basis, result = run.solver, run.basis, run.result
    wall_start = time.perf_counter()
    try:
        if run.compiled:
            _run_compiled(mbs, solver, basis, result, run.problem, run.state, run.times, run.tables, run.h, progress,
                          wall_start, run.start, run.checkpoints)
        else:
            _run_stepwise(mbs, solver, basis, result, run.problem, run.state, run.t0, run.h, run.n_steps, progress,
                          wall_start, run.start, run.checkpoints)
    except (SolverDivergenceError, LoadError) as err:
        result.info = _info(solver, basis, time.perf_counter() - wall_start - result.kernel_load_s)
        result.info["kernel_load_s"] = result.kernel_load_s
        result.store_sensors()
        err.partial_result = result
        raise
    result.info = _info(solver, basis, time.perf_counter() - wall_start - result.kernel_load_s)
    result.info["kernel_load_s"] = result.kernel_load_s
    result.info["resumed_from_step"] = run.start
    result.store_sensors()
    return result


def _prepare_run(mbs, simulationSettings, basis, resume=None):
    """What SolveDynamic and :class:`~fncf_exu.system.stepper.DynamicSolver` share: settings checked, solver,
    basis, records, checkpoints, the initial (or resumed) state and, for the compiled engine, the tabulated
    time functions."""
    settings = simulationSettings or SimulationSettings()
    ti = settings.timeIntegration
    ti.validate()
    mbs._require_assembled()
    body = mbs.body
    m = 0 if body is None else body.m
    basis = basis or FixedBasis(m)
    solver = GeneralizedAlpha(ti.generalizedAlpha, ti.newton, settings.factorizationCacheSize, settings.engine)
    n_steps, h, t0 = ti.numberOfSteps, ti.stepSize, ti.startTime
    result = Result(n_steps, mbs)
    checkpoints = Checkpoints(settings, mbs, n_steps, h)
    checkpoints.solver = solver
    limit = settings.maximumDeflection
    if limit is not None and not (np.isfinite(limit) and limit > 0):
        raise SettingsError(f"maximumDeflection must be finite and > 0 m, got {limit!r}")
    solver.deflection_limits = {i: (0.5 * o.body.radius if limit is None else float(limit))
                                for i, o in enumerate(mbs.objects) if getattr(o, "kind", None) == "fncf"}
    solver.deflection_limit = solver.deflection_limits.get(mbs.basis_body, np.inf)
    if hasattr(basis, "step_size"):
        basis.step_size = h

    if resume is None:
        start = 0
        problem = mbs.problem(basis.initial_active())
        q0, v0 = problem.initial_coordinates(t0)
        _check_initial_state(mbs, problem, t0, q0)
        state = solver.initial_state(problem, t0, q0, v0)
        if hasattr(basis, "select_initial"):
            active = basis.select_initial(state, problem)
            if active is not problem.active_modes:
                problem, state = _change_active_set(mbs, problem, state, active, basis)
    else:
        start, problem, state = checkpoints.restore(resume, result, basis, t0)
    if solver.engine == "numba":
        from fncf_exu.solvers.kernels import warm_up
        warm_up()
    compiled = solver.engine == "numba" and getattr(basis, "measure", None) in (None, "modal")
    times = t0 + h * np.arange(1, n_steps + 1)
    tables = None
    if compiled:
        values, n_valid, error = mbs.tabulate(times)    # loads and drives once, outside the timed loop
        rates, accelerations = mbs.tabulate_derivatives(times, n_valid)
        tables = SimpleNamespace(values=np.ascontiguousarray(values), n_valid=n_valid, error=error, rates=rates,
                                 accelerations=accelerations)
    return SimpleNamespace(settings=settings, solver=solver, basis=basis, result=result, checkpoints=checkpoints,
                           n_steps=n_steps, h=h, t0=t0, start=start, problem=problem, state=state, compiled=compiled,
                           times=times, tables=tables)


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
        meta = {"n_steps": self.n_steps, "h": self.h, "modes": int(result.delta.shape[1]), "form": str(self.mbs.form),
                "completed": k, "basis": basis.state() if hasattr(basis, "state") else {}}
        tmp = str(self.path) + ".tmp.npz"
        np.savez(tmp, **self._matrices(problem), q=state.q, v=state.v, a=state.a, acc=state.acc, lam=state.lam,
                 active=problem.active_modes, t=result.t[:k], delta=result.delta[:k], delta_dot=result.delta_dot[:k],
                 rec_q=result.rec_q[:k], rec_v=result.rec_v[:k], rec_lam=result.rec_lam[:k],
                 active_modes=result.active_modes[:k], constraint_residual=result.constraint_residual[:k],
                 selection_energy=(result.selection_energy[:k] if result.selection_energy is not None
                                   else np.zeros((0, result.delta.shape[1]))), meta=json.dumps(meta))
        os.replace(tmp, self.path)
        self.last = k

    def restore(self, path, result, basis, t0):
        import json
        data = np.load(path)
        meta = json.loads(str(data["meta"]))
        mine = {"n_steps": self.n_steps, "modes": int(result.delta.shape[1]), "form": str(self.mbs.form)}
        for key, value in mine.items():
            if meta[key] != value:
                raise SettingsError(f"checkpoint {str(path)!r} has {key}={meta[key]!r}, this run has {value!r}")
        if not np.isclose(meta["h"], self.h, rtol=1e-12):
            raise SettingsError(f"checkpoint {str(path)!r} has step {meta['h']!r}, this run has {self.h!r}")
        k = int(meta["completed"])
        for name in ("t", "delta", "delta_dot", "active_modes", "constraint_residual", "rec_q", "rec_v", "rec_lam"):
            getattr(result, name)[:k] = data[name]
        if data["selection_energy"].shape[0]:
            result.selection_energy = np.zeros_like(result.delta)
            result.selection_energy[:k] = data["selection_energy"]
        result.completed = k
        if hasattr(basis, "restore"):
            basis.restore(meta["basis"])
        problem = self.mbs.problem(data["active"])
        self._seed_matrices(problem, data)
        state = State(t0 + k * self.h, data["q"], data["v"], data["a"], data["acc"], data["lam"])
        self.last = k
        return k, problem, state

    # The iteration matrices in use when the checkpoint was written: a resumed run iterates with the very
    # same ones (not ones rebuilt at the resume state), so it reproduces the uninterrupted run bitwise.
    def _matrices(self, problem):
        solver, h, out = getattr(self, "solver", None), self.h, {}
        if solver is None:
            return out
        template = getattr(solver, "_templates", {}).get((problem.key[:2], h))
        if template is not None:
            out["mat_template"], out["mat_template_frame"] = template[0], np.float64(template[1])
        inverse = solver.cache._entries.get((problem.key, h, "inverse"))
        if inverse is not None:
            out["mat_inverse"], out["mat_inverse_frame"] = inverse[0], np.float64(inverse[1])
        lu = solver.cache._entries.get((problem.key, h))
        if lu is not None:
            (out["mat_lu"], out["mat_piv"]), out["mat_lu_frame"] = lu[0], np.float64(lu[1])
        return out

    def _seed_matrices(self, problem, data):
        solver, h = getattr(self, "solver", None), self.h
        if solver is None:
            return
        if "mat_template" in data:
            solver.__dict__.setdefault("_templates", {})[(problem.key[:2], h)] = (
                data["mat_template"], float(data["mat_template_frame"]))
        if "mat_inverse" in data:
            solver.cache.put((problem.key, h, "inverse"), (np.ascontiguousarray(data["mat_inverse"]),
                                                          float(data["mat_inverse_frame"])))
        if "mat_lu" in data:
            solver.cache.put((problem.key, h), ((data["mat_lu"], data["mat_piv"]), float(data["mat_lu_frame"])))


def _run_stepwise(mbs, solver, basis, result, problem, state, t0, h, n_steps, progress, wall_start, start,
                  checkpoints):
    """One Python-level step at a time (the numpy engine, the seed energy measure)."""
    report_every = max(1, n_steps // 20)
    for step in range(start + 1, n_steps + 1):
        state = solver.step(problem, state, h, step, t1=t0 + step * h)
        bound = _deflection_bound(mbs, solver, problem, state.q)
        if bound > 1.0:
            raise solver._diverged(f"the deflection bound Σ|δ_k| max|φ_k| exceeds maximumDeflection by a factor "
                                   f"{bound:.3g}: far outside the small-deformation range of a linear modal body "
                                   f"(running away?)", step, state.t, [], problem)
        _record(result, step - 1, problem, state)
        new_active = basis.select(state, problem, result, step - 1)
        if new_active is not problem.active_modes:
            problem, state = _change_active_set(mbs, problem, state, new_active, basis)
        if checkpoints.due(step):
            checkpoints.save(step, problem, state, result, basis)
        if progress and step % report_every == 0:
            progress(step, n_steps, state.t, time.perf_counter() - wall_start)
    return problem, state


def _deflection_bound(mbs, solver, problem, q):
    pos, w, owner = problem.bound_data(solver.deflection_limits)
    if not pos.size:
        return 0.0
    return float(np.max(np.bincount(owner, np.abs(q[pos]) * w)))


_RULES = {None: 0, "predictive": 1, "seed": 2}
CONVERGED_CONSTRAINTS = 0.1     # Newton also iterates until |c|∞ ≤ this × newton.constraintTolerance
# a VariableBasis under frame reuse changes its active set inside the compiled loop (False: back in Python at
# every change, the earlier path, kept as the cross-check of tests/test_variable_kernel.py)
IN_KERNEL_SELECTION = True


def _run_compiled(mbs, solver, basis, result, problem, state, times, tables, h, progress, wall_start, start,
                  checkpoints):
    """Stretches of steps in one compiled call; back in Python only where the basis may change its
    active set, where the iteration matrix needs refreshing, and for progress reports."""
    q, v, a, acc, lam, selection, dwell, chunk = _compiled_inputs(solver, basis, result, state, times, start,
                                                                  checkpoints)
    i = start
    n_run = tables.n_valid
    n_steps = times.size
    mbs._run_table = (times, tables.values)
    in_kernel = _modal_load_table(basis, problem, tables, int(selection[0]), result.delta.shape[1])
    try:
        if in_kernel:       # the set changes inside the compiled loop: no return to Python per change
            if progress is None and not checkpoints.every_steps:
                chunk = n_steps
            _variable_loop(mbs, solver, basis, result, problem, times, tables, h, progress, wall_start, checkpoints,
                           q, v, a, acc, lam, selection, dwell, chunk, i, n_run, n_steps)
            return
        if progress is None and not checkpoints.every_steps and problem._rot[0] < 0:
            # without frame reuse nothing is set per stretch (the Newton matrix is refreshed in the kernel): one call
            # (20 cost 5 % of slider-crank-flexible in calls and per-call set-up; the kernel's rent-or-buy count of the
            # stale matrix no longer restarts every twentieth of the run)
            chunk = n_steps
        _compiled_loop(mbs, solver, basis, result, problem, times, tables, h, progress, wall_start, checkpoints,
                       q, v, a, acc, lam, selection, dwell, chunk, i, n_run, n_steps)
    finally:
        mbs._run_table = None
        mbs._load_values_t = None


def _matrix_rate(solver, problem, t1, h):
    """The co-rotational rate the Newton matrix carries: a driven frame's θ̇(t1) (kernels.integrate forms the same),
    else 0 (a free frame's W follows its state: the W = 0 matrix serves as a modified-Newton matrix). Set per
    compiled stretch of :func:`_compiled_loop`; the in-kernel variable loop keeps W = 0 (its set changes update
    template inverses, and it runs the whole ramp in one stretch)."""
    if problem.corotational_ints(solver.alpha_settings)[0] != 2:
        return 0.0
    return solver.driven_rate(float(problem.drive_rate(t1)), h)


def _modal_load_table(basis, problem, tables, rule, m):
    """Puts the predictive rule's per-step modal loads into ``tables``; True where the variable basis changes
    its set inside the compiled loop (frame reuse)."""
    tables.modal_loads = (np.ascontiguousarray(tables.values @ problem.modal_patterns) if rule == 1
                          else np.zeros((1, m)))
    return rule > 0 and problem._rot[0] >= 0 and isinstance(basis, VariableBasis) and IN_KERNEL_SELECTION


def _compiled_inputs(solver, basis, result, state, times, start, checkpoints):
    """(q, v, a, acc, lam, selection, dwell, chunk): the compiled loop's state arrays and basis parameters."""
    n_steps = times.size
    result.t[:] = times
    if result.selection_energy is None:
        result.selection_energy = np.zeros_like(result.delta)
    q, v, a, acc, lam = (np.array(x, dtype=float) for x in (state.q, state.v, state.a, state.acc, state.lam))
    rule = _RULES[getattr(basis, "reactivation", None)]
    previous_total = result.modal_energy_total(start - 1) if start > 0 else np.inf
    selection = np.array([rule, getattr(basis, "threshold_abs", 0.0), getattr(basis, "threshold_rel", 0.0),
                          previous_total, getattr(basis, "hysteresis", 1.0), solver.newton.constraintTolerance])
    dwell = np.asarray(getattr(basis, "dwell_until", np.zeros(result.delta.shape[1])), dtype=float)
    chunk = max(1, n_steps // 20)
    if checkpoints.every_steps:
        chunk = min(chunk, checkpoints.every_steps)
    return q, v, a, acc, lam, selection, dwell, chunk


def _compiled_loop(mbs, solver, basis, result, problem, times, tables, h, progress, wall_start, checkpoints,
                   q, v, a, acc, lam, selection, dwell, chunk, i, n_run, n_steps):
    from fncf_exu.solvers import kernels
    fresh_needed = False
    while i < n_run:
        Jinv, frame0, fresh = solver.compiled_matrix(problem, h, times[i], q, lam, fresh_needed,
                                                     _matrix_rate(solver, problem, times[i], h))
        P = problem.kernel_data()
        nt = solver.newton
        ints = np.array([problem._rot[0], problem._rot[1], nt.maxIterations, fresh,
                         *problem.corotational_ints(solver.alpha_settings)], dtype=np.int64)
        floats = solver.kernel_floats(h, frame0, CONVERGED_CONSTRAINTS)
        rec = _record_data(result, problem)
        stop = min(n_run, (i // chunk + 1) * chunk)
        basis_data, bound_data = problem.basis_data(dwell, tables.modal_loads), problem.bound_data(solver.deflection_limits)
        projection = _projection_data(solver, problem, times[i], q, tables)
        kernel_start = time.perf_counter()
        status, i_ret, iterations, norms, selection[3] = kernels.integrate(
            q, v, a, acc, lam, P, tables.values, times, Jinv, problem.group, problem._px, problem._py, ints, floats,
            selection, basis_data, bound_data, rec, i, stop, projection)
        solver.stats.stepping_time_s += time.perf_counter() - kernel_start
        _store_records(result, problem, rec, i, i_ret + (1 if status == kernels.SELECT else 0))
        solver.stats.newton_iterations += iterations
        solver.stats.factorizations += int(norms[3])
        solver.stats.jacobian_updates += int(norms[3])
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
        _raise_status(solver, status, norms, i, times, problem)
    if tables.error is not None:
        raise tables.error
    return problem, q, v, a, acc, lam, i


def _variable_inputs(mbs):
    """integrate_variable's arguments fixed by the assembled system: (full problem, its kernel data, pxf, pyf, rotf,
    the layout of :func:`_variable_layout`, M_γ,frame); kept with the assembly (Assemble or a change drops them: a
    one-step driver such as the two-way drum enters the loop every step)."""
    held = getattr(mbs._assembled, "variable_inputs", None)
    if held is None:
        full, rot = mbs.full, mbs.rotation
        full_problem = mbs.problem(None)
        held = mbs._assembled.variable_inputs = (
            full_problem, full_problem.kernel_data(),
            np.concatenate([rot.coords, full.nq + rot.rows]).astype(np.int64),
            np.concatenate([rot.coords + 1, full.nq + rot.rows + 1]).astype(np.int64),
            np.array([rot.cos, rot.sin], dtype=np.int64), _variable_layout(mbs), _inertia_t(mbs.body))
    return held


def _variable_layout(mbs):
    """(δ (m), γ (m, r), mode rows (m, r), ρ, frame) of the basis body in full numbering (kernels.integrate_variable)."""
    body, b = mbs.body, mbs.basis_body
    obj = mbs.objects[b]
    full_lay = body.layout(None)
    start = mbs.coordinate_index(b)[0]
    m, r = body.m, body.r
    d0 = start + body.d + body.r
    modes = np.arange(m)
    delta = (d0 + modes).astype(np.int64)
    gamma = (d0 + m + r * modes[:, None] + np.arange(r)).astype(np.int64)
    rows = np.asarray(obj.rows, dtype=np.int64)[full_lay.n_orth + r * modes[:, None] + np.arange(r)]
    rho = (start + full_lay.rho).astype(np.int64)
    frame = np.concatenate([start + full_lay.t, start + full_lay.rho]).astype(np.int64)
    return delta, np.ascontiguousarray(gamma), np.ascontiguousarray(rows), rho, frame


def _variable_loop(mbs, solver, basis, result, problem, times, tables, h, progress, wall_start, checkpoints,
                   q, v, a, acc, lam, selection, dwell, chunk, i, n_run, n_steps):
    """:func:`_compiled_loop` for a :class:`VariableBasis` under frame reuse: the kernel decides and applies the
    set changes (kernels.integrate_variable); Python only for matrix refreshes, progress and checkpoints."""
    from fncf_exu.solvers import kernels
    body = mbs.body
    m = body.m
    full_problem, Pf, pxf, pyf, rotf, lay_f, inertia_t = _variable_inputs(mbs)
    nt = solver.newton
    rules = np.array([getattr(basis, "dwell_periods", 0.0), getattr(basis, "dwell_time", 0.0)])
    mask = np.zeros(m, dtype=bool)
    mask[problem.active_modes] = True
    events = np.empty((max(64, 4 * m), 5))
    counters = np.zeros(7, dtype=np.int64)
    vstats = solver.__dict__.setdefault("variable_stats", {"set_changes": 0, "set_inverse_fresh": 0,
                                                           "set_inverse_updates": 0, "compiled_stretches": 0,
                                                           "set_returns": 0})
    bound_f = full_problem.bound_data(solver.deflection_limits)
    ga = solver.alpha_settings
    project = bool(ga.projectVelocityAcceleration) and problem.nc > 0
    fresh_needed = False
    loaded = False
    while i < n_run:
        Jinv, frame0, fresh = solver.compiled_matrix(problem, h, times[i], q, lam, fresh_needed)
        templated = solver.is_template_inverse(problem, h)
        J_T = solver._template(problem, h, times[i], q, lam, solver.beta_prime(h))[0]
        G_full = solver.full_template_inverse(problem, h) if selection[0] == 2 else np.zeros((0, 0))
        GA_full = np.zeros((0, 0))
        if project:
            A_T, Ainv, frame_p = solver.projection_set_inverse(problem, times[i], q)
            if selection[0] == 2:
                GA_full = solver.projection_set_inverse(full_problem, times[i], None)[1]
            proj_f = (frame_p, tables.rates, tables.accelerations, np.array([1, ga.projectionRefinementSweeps,
                      bool(ga.projectMultipliers)], dtype=np.int64), np.zeros((1, 0)), _no_split())
        else:
            A_T, Ainv = np.zeros((0, 0)), np.zeros((0, 0))
            d = _projection_data(solver, problem, times[i], q, tables)
            proj_f = (d[1], d[2], d[3], d[8], d[0], d[9])
        ints = np.array([problem._rot[0], problem._rot[1], nt.maxIterations, fresh,
                         *problem.corotational_ints(solver.alpha_settings)], dtype=np.int64)
        floats = solver.kernel_floats(h, frame0, CONVERGED_CONSTRAINTS)
        rec_f = (result.delta, result.delta_dot, result.active_modes, result.constraint_residual,
                 result.selection_energy, result.q_index, result.rec_q, result.rec_v, result.lam_index, result.rec_lam)
        stop = min(n_run, (i // chunk + 1) * chunk)
        args = (q, v, a, acc, lam, mask, Jinv, Ainv, templated, Pf, tables.values, times, ints, floats, selection,
                rules, dwell, tables.modal_loads, body.omega, inertia_t, lay_f, full_problem.group, pxf, pyf,
                rotf, bound_f, rec_f, J_T, G_full, A_T, GA_full, i, stop, proj_f, events, counters)
        if not loaded:
            result.kernel_load_s += _load_kernel(kernels.integrate_variable, args)
            loaded = True
        kernel_start = time.perf_counter()
        (status, i_ret, iterations, norms, q, v, a, acc, lam, mask, Jinv, Ainv, templated, events) = \
            kernels.integrate_variable(*args)
        solver.stats.stepping_time_s += time.perf_counter() - kernel_start
        new_active = np.flatnonzero(mask)
        if not np.array_equal(new_active, problem.active_modes):
            problem = mbs.problem(new_active)
            solver.put_inverse(problem, h, Jinv, frame0, templated)
            if project:
                solver.cache.put((problem.key, "projection-set-inverse"), (A_T, Ainv, frame_p))
        for e in events[:counters[0]]:
            basis.events.append((float(e[0]), int(e[1]), float(e[2]), float(e[3]), float(e[4])))
        basis.reactivations += int(counters[1])
        vstats["set_changes"] += int(counters[2])
        vstats["set_inverse_fresh"] += int(counters[3])
        vstats["set_inverse_updates"] += int(counters[4])
        vstats["compiled_stretches"] += int(counters[5])
        vstats["set_returns"] += int(counters[6])
        solver.stats.factorizations += int(counters[3])
        counters[:] = 0
        solver.stats.newton_iterations += iterations
        solver.stats.factorizations += int(norms[3])
        solver.stats.jacobian_updates += int(norms[3])
        fresh_needed = False
        if status == kernels.DONE:
            solver.stats.steps += i_ret - i
            result.completed = i = i_ret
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
        _raise_status(solver, status, norms, i, times, problem)
    if tables.error is not None:
        raise tables.error
    return problem, q, v, a, acc, lam, i


def _raise_status(solver, status, norms, i, times, problem):
    from fncf_exu.solvers import kernels
    nt = solver.newton
    if status == kernels.TOO_LARGE:
        what = (f"the deflection bound Σ|δ_k| max|φ_k| exceeds maximumDeflection by a factor {norms[2]:.3g}: "
                f"far outside the small-deformation range of a linear modal body (running away?)")
    elif status == kernels.CONSTRAINTS_VIOLATED:
        what = (f"converged increments but constraint residual {norms[1]:.3e} > newton.constraintTolerance="
                f"{nt.constraintTolerance:g} (the solution is running away)")
    elif status == kernels.NOT_FINITE:
        what = "Newton increment is not finite"
    else:
        what = f"Newton did not converge in {nt.maxIterations} iterations"
    raise solver._diverged(what, i + 1, times[i], [tuple(norms)], problem)


def _projection_data(solver, problem, t, q, tables):
    """The ``projection`` tuple of :func:`fncf_exu.solvers.kernels.integrate`."""
    from fncf_exu.solvers import kernels
    ga = solver.alpha_settings
    flags = np.array([bool(ga.projectVelocityAcceleration) and problem.nc > 0, ga.projectionRefinementSweeps,
                      bool(ga.projectMultipliers)], dtype=np.int64)
    if flags[0] and problem._rot[0] < 0:       # no frame reuse: the full inverse, refined in the kernel
        Pc, frame = solver.projection_inverse(problem, t, q), np.zeros(1)
        split = _no_split()
    elif flags[0]:
        Pc, frame, split = solver.projection_columns(problem, t, q)
    else:
        Pc, frame = np.zeros((problem.nq + problem.nc, problem.nc)), np.zeros(1)
        split = _no_split()
    pairs = getattr(problem, "_projection_pairs", None)      # once per active set: 325 calls per variable run
    if pairs is None:
        px, py, nq = problem._px, problem._py, problem.nq
        qsel, csel = px < nq, px >= nq
        pairs = problem._projection_pairs = (px[qsel], py[qsel], px[csel] - nq, py[csel] - nq)
    return (Pc, frame, tables.rates, tables.accelerations, *pairs, flags, split)


@functools.lru_cache(maxsize=1)
def _no_split():
    """The empty split of :func:`fncf_exu.solvers.kernels.split_columns` (read only in the kernel)."""
    from fncf_exu.solvers import kernels
    return kernels.split_columns(np.zeros((1, 0)), 1)


def _record_data(result, problem):
    """The ``rec`` tuple of the kernel: records in place, recorded coordinates mapped to this active set."""
    A = problem.arrays
    rq_pos = np.ascontiguousarray(A.qmap[result.q_index]).astype(np.int64)
    rl_pos = np.ascontiguousarray(A.cmap[result.lam_index]).astype(np.int64)
    return (result.delta, result.delta_dot, result.active_modes, result.constraint_residual, result.selection_energy,
            rq_pos, result.rec_q, result.rec_v, rl_pos, result.rec_lam)


def _store_records(result, problem, rec, i0, i1):
    """Recorded coordinates of dropped modes are zero (they left the system)."""
    if result.q_index.size:
        dropped = rec[5] < 0
        result.rec_q[i0:i1, dropped] = 0.0
        result.rec_v[i0:i1, dropped] = 0.0


def _load_kernel(dispatcher, args):
    """Loads ``dispatcher`` from numba's cache (or compiles it) for the types of ``args``, without running it;
    returns the seconds that took. SolveDynamic leaves them out of wall_time_s, as it leaves out kernels.warm_up:
    a one-time cost of the process (about 0.1 s for integrate_variable), not of the run."""
    if dispatcher.overloads:           # loaded already: a run pays its own dispatch, as for every other kernel
        return 0.0                     # (.signatures hashes every argument type: ~0.15 ms a call)
    import numba
    start = time.perf_counter()
    dispatcher.compile(tuple(numba.typeof(x) for x in args))
    return time.perf_counter() - start


def _info(solver, basis, wall):
    s = solver.stats
    return {"wall_time_s": wall, "steps": s.steps, "newton_iterations": s.newton_iterations,
            "jacobian_updates": s.jacobian_updates, "factorizations": s.factorizations,
            "factorization_cache_hits": s.cache_hits, "factorization_cache_size": len(solver.cache),
            "projection_factorizations": s.projection_factorizations, "stepping_time_s": s.stepping_time_s,
            **getattr(solver, "variable_stats", {}), **basis.summary()}


def _record(result, i, problem, state):
    lay = problem.lay
    result.t[i] = state.t
    if lay is not None:
        result.delta[i, lay.active_modes] = state.q[lay.delta]
        result.delta_dot[i, lay.active_modes] = state.v[lay.delta]
        result.active_modes[i, lay.active_modes] = True
    result.constraint_residual[i] = state.constraint_residual
    pos = problem.arrays.qmap[result.q_index]
    ok = pos >= 0
    result.rec_q[i, ok], result.rec_v[i, ok] = state.q[pos[ok]], state.v[pos[ok]]
    lpos = problem.arrays.cmap[result.lam_index]
    ok = lpos >= 0
    result.rec_lam[i, ok] = state.lam[lpos[ok]]
    result.completed = i + 1


def _change_active_set(mbs, problem, state, new_active, basis):
    """Carry the state to a new active set: dropped modes become exactly zero in every array (they
    leave the system), new ones start at the basis' restart values with γ = δ ρ consistent."""
    full = mbs.full
    new_problem = mbs.problem(new_active)
    old_q, new_q = problem.arrays.keep_q, new_problem.arrays.keep_q
    vectors = []
    for x in (state.q, state.v, state.a, state.acc):
        y = np.zeros(full.nq)
        y[old_q] = x
        vectors.append(y)
    q, v, a, acc = vectors
    body = mbs.body
    was_active = np.zeros(body.m, dtype=bool)
    was_active[problem.active_modes] = True
    started = new_problem.active_modes[~was_active[new_problem.active_modes]]
    if started.size:
        delta, delta_dot = basis.restart_values(started)
        full_lay = body.layout(None)
        start = mbs.coordinate_index(mbs.basis_body)[0]
        rho_i = start + full_lay.rho
        rho, rho_d, rho_dd = q[rho_i], v[rho_i], a[rho_i]
        d0 = start + body.d + body.r
        g0 = d0 + body.m + body.r * started[:, None] + np.arange(body.r)
        q[d0 + started], v[d0 + started] = delta, delta_dot
        q[g0] = np.outer(delta, rho)
        v[g0] = np.outer(delta_dot, rho) + np.outer(delta, rho_d)
        a[g0] = 2 * np.outer(delta_dot, rho_d) + np.outer(delta, rho_dd)     # δ̈ = 0
        acc[g0] = a[g0]
    lam = np.zeros(full.nc)
    lam[problem.arrays.keep_c] = state.lam
    return new_problem, State(state.t, q[new_q], v[new_q], a[new_q], acc[new_q], lam[new_problem.arrays.keep_c],
                              state.constraint_residual)


def print_progress(step, n_steps, t, wall):
    """A one-line terminal progress report."""
    rate = wall / step
    sys.stderr.write(f"\r  step {step}/{n_steps}  t={t:.4f} s  {1e3 * rate:.3f} ms/step  "
                     f"ETA {rate * (n_steps - step):.1f} s ")
    if step == n_steps:
        sys.stderr.write("\n")
    sys.stderr.flush()
