"""The pinned, driven rotor as an FNCF system stepped with the DEM (SPEC §13): the interface of
:class:`~fncf_exu.coupling.modal_structure.ModalStructure`, backed by the project's items and solver (ObjectFNCF,
PinnedReference, PrescribedRotation, LoadBodyExternal, :class:`~fncf_exu.system.stepper.DynamicSolver`), so the
body's physics is the one written in the items, and a variable basis runs on it.

* One structural step per DEM step (generalized-α, the system's projection).
* A contact impulse: its modal part on the modes with ω_k·dt ≤ ``low_mode_limit`` is a velocity jump
  (:meth:`DynamicSolver.ApplyImpulse`: the FNCF generalized impulse, projected on the constraints); on the other
  modes it is a force held over the next step (they ring many times per step; a jump would put energy in them
  that no sphere paid for). Its moment about the pin is part of the jump: the drive reacts it impulsively.
* Drive work: the drive constraint's power λ c_t (its multiplier times ∂c/∂t; exact for an ideal rheonomic
  constraint, ∫ by the trapezoid over each step) plus, at a jump, μ c_t of its constraint impulse μ (exact).
  Not from the angular momentum: that needs the body's inertia split, which is the item's business.
* Damping dissipation: h v̄ᵀDv̄ per step, v̄ the step's mean velocity, with the system's damping matrix: exactly
  what the trapezoidal rule (generalized-α at ρ∞ = 1, the default here) dissipates on the linear part.
* Cost: per DEM step one compiled call writes the load row, the generalized-α step is the compiled loop's kernel,
  one compiled call keeps the books, and a contact impulse is one compiled call (generalized impulse, KKT jump,
  books; :mod:`fncf_exu.system.step_kernels`). Sets whose numbering is not the full one (a variable basis that
  dropped modes) take the Python path, the same kernels' pieces one by one.
* Modes with ω_k·dt > ``low_mode_limit`` (``unresolved="quasi-static"``, the default) are not in the FNCF body: they
  follow their held force quasi-statically, q_k = f_k/ω_k², without velocity, as in ModalStructure (the spin's
  load on them, ~1e-10 m at 100 rpm, is left out). ``"integrated"`` keeps every mode in the body: generalized-α
  then integrates modes with ω·dt up to 15 at the DEM step, and the held forces pump them (measured: the
  sphere-impact audit creates 176 % of the impact energy at ρ∞ = 1, 15 % at ρ∞ = 0).
"""
from types import SimpleNamespace

import numpy as np

from fncf_exu import system as fs
from fncf_exu.coupling.modal_boundary import ModalBoundary
from fncf_exu.errors import LoadError, SettingsError
from fncf_exu.items.load_body_external import LoadBodyExternal
from fncf_exu.system import step_kernels as SK
from fncf_exu.system.stepper import DynamicSolver

UNRESOLVED = ("quasi-static", "integrated")
_NONE = np.zeros(0)
DEFAULT_SPECTRAL_RADIUS = 1.0      # no numerical dissipation: the books close (tests/test_fncf_structure.py)


class FNCFStructure(ModalBoundary):
    """``model`` (2D :class:`~fncf_exu.fem.modal.ModalModel`) pinned at its reference point, its angle prescribed by
    ``drive``; modal damping ratio ``damping_ratio``; ``t_end`` the horizon (steps are tabulated once);
    ``basis`` None (all modes), a VariableBasis over the integrated modes, or a function of their count that
    makes one; starts from the static state of t = 0 (SolveStatic)."""

    def __init__(self, model, drive, dt, damping_ratio=0.0, low_mode_limit=1.0, t_end=1.0, basis=None,
                 spectral_radius=DEFAULT_SPECTRAL_RADIUS, form="compact", static_start=True, unresolved="quasi-static"):
        if not (np.isfinite(dt) and dt > 0):
            raise SettingsError(f"dt must be finite and > 0, got {dt!r}")
        if not (np.isfinite(damping_ratio) and 0 <= damping_ratio < 1):
            raise SettingsError(f"damping_ratio must lie in [0, 1), got {damping_ratio!r}")
        if model.dim != 2:
            raise SettingsError(f"FNCFStructure is planar; the model has dim {model.dim!r}")
        self.model, self.drive, self.dt = model, drive, float(dt)
        self.m = int(model.n_modes)
        self.omega = np.asarray(model.omega, dtype=float)
        self.zeta = float(damping_ratio)
        self.low = self.omega * self.dt <= low_mode_limit
        if unresolved not in UNRESOLVED:
            raise SettingsError(f"unresolved must be one of {', '.join(UNRESOLVED)}, got {unresolved!r}")
        if unresolved == "quasi-static" and not np.all(self.low[:int(self.low.sum())]):
            raise SettingsError("the modes must be sorted by frequency (the resolved ones first)")
        self.unresolved = unresolved
        # the modes in the FNCF body: all, or the resolved ones (at least one: the rigid limit keeps its first mode)
        self.n_body = self.m if unresolved == "integrated" else max(1, int(self.low.sum()))
        # quasi-static: q_k = f_k / ω_k², no velocity (in the rigid limit the body's one mode is unresolved too: it
        # takes no load and stays at its static state)
        self._static = np.flatnonzero(~self.low) if unresolved == "quasi-static" else np.zeros(0, dtype=int)
        self._loaded = np.ones(self.n_body, bool) if unresolved == "integrated" else self.low[:self.n_body]
        self.q_static = np.zeros(self._static.size)
        self.modes3 = np.asarray(model.mode_vectors(), dtype=float)                # (m, n, 2)
        mbs = self.mbs = fs.MainSystem()
        body_model = model if self.n_body == self.m else model.truncated(self.n_body)
        self.body = mbs.AddObject(fs.ObjectFNCF(body_model, form, dampingRatio=damping_ratio,
                                                referenceRotation=float(drive.angle(0.0)),
                                                initialAngularVelocity=float(drive.angular_velocity(0.0))))
        mbs.AddConstraint(fs.PinnedReference(self.body))
        self.drive_item = fs.PrescribedRotation(drive, self.body)
        mbs.AddConstraint(self.drive_item)
        self.load = LoadBodyExternal(self.body)
        mbs.AddLoad(self.load)
        mbs.Assemble()
        n = max(1, int(np.ceil(t_end / self.dt - 1e-9)))
        settings = fs.time_step_settings(self.dt, n * self.dt)
        settings.timeIntegration.generalizedAlpha.spectralRadius = spectral_radius
        # the drum turns at Ωh ~ 1e-3 per DEM step, where the projection alone is stable (tools/stability_map.py);
        # the co-rotational drive's Newton matrix follows θ̇ through the spin-up and would be rebuilt every few
        # one-step calls: 144 against 75 µs of structure per DEM step (tools/bench_drum.py, 0.3 s)
        settings.timeIntegration.generalizedAlpha.corotationalDrive = False
        settings.maximumDeflection = 10.0          # the coupling reports deflections; no run-away guard here
        if static_start:
            fs.SolveStatic(mbs, settings)
        if callable(basis):
            basis = basis(self.n_body)
        if basis is not None and getattr(basis, "n_modes", self.n_body) != self.n_body:
            raise SettingsError(f"the basis has {basis.n_modes} modes; the integrated body has {self.n_body} (the modes "
                                f"with omega*dt <= {low_mode_limit!r})")
        self.solver = DynamicSolver(mbs, settings, basis).InitializeSolver()
        obj = mbs.objects[self.body]
        self._lay = obj.body.layout(None)
        self._start = mbs.coordinate_index(self.body)[0]
        self._drive_row = int(self.drive_item.rows)
        self._drive_terms = _row_terms(mbs.full.c_lin, self._drive_row)
        self._drive_cache = {}                     # per active set (problem.key: includes mbs.version)
        self._omega2_static = self.omega[self._static] ** 2
        self._loaded_modes = np.flatnonzero(self._loaded)
        self.held = np.zeros(self.m)               # modal force over the next step
        self.held_moment = 0.0
        # drive work and impulse, damping dissipation, work of the jumps and of the held forces (and moments), and
        # the drive power and torque now: one array the compiled books update in place
        self._books = np.zeros(SK.N_BOOKS)
        self.received_impulse = np.zeros(self.mbs.full.nq)   # Σ generalized impulses (jumps + held force · dt)
        self._books[SK.POWER], self._books[SK.TORQUE] = self._step_powers()
        self._Q_prev = np.zeros(self.mbs.full.nq)
        self._Q = np.zeros(self.mbs.full.nq)
        self._low_c = np.ascontiguousarray(self.low, dtype=np.bool_)
        self._kernel_cache = {}                    # per active set: the compiled books' arguments (or None)
        self._plan = None
        self._drive_at = (-1, 0.0, 0.0)
        self._modal_layout = None
        self._q_at = None
        self._state_at = None                      # (step, set, q, v) after a step, until a jump changes v
        self._node_views = {}
        self._wakes = hasattr(self.solver.basis, "threshold_abs")   # a variable basis: impulses may wake modes
        self._warm_up()

    def _warm_up(self):
        """Load a step's and a jump's compiled calls (numba's cache) outside any timed loop: each on copies (the
        jump with a non-finite impulse, which it refuses before anything), nothing of the state changes."""
        s, plan = self.solver, self._kernel_arrays()
        row = s.load_row() if plan is not None else None
        if row is None or self._wakes:
            return
        s.problem.kernel_data()                 # (cached on the set: the first step's arguments)
        copies = lambda xs: tuple(x.copy() if isinstance(x, np.ndarray) else x for x in xs)   # noqa: E731
        values, q0, v0 = copies(plan.buffers)
        SK.structure_load_row(self.held.copy(), _NONE, 0.0, self._static, self._omega2_static, self._loaded_modes,
                              np.empty(self._static.size), values, self.load._values.copy(), row.copy(),
                              self.load.columns, s.q, s.v, q0, v0)
        F, F1 = s.jump_functions()
        SK.structure_step_books_held(self._books.copy(), q0, v0, s.q, s.v, s.lam, F, F1, values, self.q_static.copy(),
                                     np.empty(self.m), np.empty(self.m), SK.hold(copies(plan.books)))
        n = s.problem.nq + s.problem.nc
        fixed = SK.hold((self.received_impulse.copy(), self._low_c, self.dt, *s.jump_arrays(), s.jump_c_acc,
                         *plan.jump))
        SK.structure_jump_held(self._books.copy(), self.held.copy(), np.full(self.m, np.nan), 0.0, s.q, s.v, s.a,
                               s.acc, s.lam, F, F1, np.zeros((0, 0)), 0.0, False, np.zeros((0, 0)), 0.0, False, True,
                               np.empty((n, n)), np.empty(s.problem.nc), fixed)

    # ------------------------------------------------------------------ books

    def _book(index, doc):
        def get(self):
            return float(self._books[index])

        def put(self, value):
            self._books[index] = value
        return property(get, put, doc=doc)

    drive_work = _book(SK.DRIVE_WORK, "Work of the drive constraint on the body [J].")
    drive_impulse = _book(SK.DRIVE_IMPULSE, "∫ drive torque dt [N·m·s] (the jumps' impulsive part included).")
    damping_dissipation = _book(SK.DAMPING, "Energy the structural damping took [J].")
    impulse_work = _book(SK.IMPULSE_WORK, "Work of the applied jumps on the body [J].")
    load_work = _book(SK.LOAD_WORK, "Work of the held forces and moments [J].")
    del _book

    # ------------------------------------------------------------------ state

    @property
    def t(self):
        return self.solver.t

    def _modal(self, x, static=None):
        out = np.zeros(self.m)
        p = self.solver.problem
        out[p.active_modes] = x[p.lay.delta]
        if static is not None:
            out[self._static] = static          # (over an unresolved mode of the body: the rigid limit)
        return out

    @property
    def q(self):
        return self._q_now().copy()

    def _q_now(self):
        """q over all modes, kept while the step and the active set are (a jump changes q̇ only)."""
        now = self._q_at
        if now is None or now[0] != self.solver.i or now[1] is not self.solver.problem:
            now = self._q_at = (self.solver.i, self.solver.problem, self._modal(self.solver.q, self.q_static))
        return now[2]

    def node_deflection(self, node, q=None):
        """Body-frame deflection (2,) of a node (ModalBoundary's product, its mode-shape view kept per node)."""
        view = self._node_views.get(node)
        if view is None:
            view = self._node_views[node] = self.modes3[:, node, :].T
        return view @ (self._q_now() if q is None else q)

    @property
    def v(self):
        return self._modal(self.solver.v, 0.0)

    def theta(self, t=None):
        return self._drive_now()[1] if t is None else float(self.drive.angle(t))

    def theta_dot(self, t=None):
        return self._drive_now()[2] if t is None else float(self.drive.angular_velocity(t))

    def _drive_now(self):
        """(step, θ, θ̇) of the drive now, evaluated once per step."""
        now = self._drive_at
        if now[0] != self.solver.i:
            t = self.t
            now = self._drive_at = (self.solver.i, float(self.drive.angle(t)), float(self.drive.angular_velocity(t)))
        return now

    def boundary_state(self):
        """(θ, θ̇, q, v) now: what a coupling places its contact points with (q, v over all modes, as the
        properties; the unresolved modes quasi-static)."""
        p = self.solver.problem
        now = self._state_at
        if now is not None and now[0] == self.solver.i and now[1] is p:      # the step's books wrote it
            q, v = now[2], now[3]
            self._state_at = None
        else:
            lay = self._modal_layout
            if lay is None or lay[0] is not p:
                c = np.ascontiguousarray
                lay = self._modal_layout = (p, c(p.active_modes, dtype=np.int64), c(p.lay.delta, dtype=np.int64))
            q, v = np.empty(self.m), np.empty(self.m)
            SK.modal_state(self.solver.q, self.solver.v, lay[1], lay[2], self._static,
                           np.ascontiguousarray(self.q_static, dtype=float), q, v)
        self._q_at = (self.solver.i, p, q.copy())
        now = self._drive_now()
        return now[1], now[2], q, v

    def kinetic_energy(self):
        v = self.solver.v
        return float(0.5 * v @ (self.solver.problem.mass @ v))

    def strain_energy(self):
        q = self.solver.q
        w = self.omega[self._static]
        return float(0.5 * q @ (self.solver.problem.stiffness @ q) + 0.5 * np.sum((w * self.q_static) ** 2))

    def energy(self):
        return self.kinetic_energy() + self.strain_energy()

    @property
    def active_modes(self):
        return self.solver.active_modes

    # ------------------------------------------------------------------ the drive's power

    def _drive_positions(self):
        """Per active set: positions in the active numbering of the drive row's coordinates j, of the coordinates
        whose ±value is ∂q_j/∂θ, those signs, and of the drive row in λ (-1: dropped, value 0)."""
        p = self.solver.problem
        hit = self._drive_cache.get(p.key)
        if hit is None:
            j = self._drive_terms[0]
            rho = self._start + self._lay.rho
            src = np.full(self.mbs.full.nq, -1, dtype=np.int64)
            sign = np.zeros(self.mbs.full.nq)
            src[rho[0::2]], sign[rho[0::2]] = rho[1::2], -1.0        # ∂ρ/∂θ, column by column
            src[rho[1::2]], sign[rho[1::2]] = rho[0::2], 1.0
            qmap = p.arrays.qmap
            pj = qmap[j]
            pt = np.where(src[j] >= 0, qmap[np.maximum(src[j], 0)], -1)
            c = np.ascontiguousarray
            hit = self._drive_cache[p.key] = (c(np.maximum(pj, 0), dtype=np.int64), c(pj >= 0), c(np.maximum(pt, 0),
                                              dtype=np.int64), c(np.where(pt >= 0, sign[j], 0.0)),
                                              int(p.arrays.cmap[self._drive_row]))
        return hit

    def _drive_factor(self):
        """(∂c/∂t, C_q·∂q/∂θ) of the drive row at the current state (c = ρ₁ cos θ(t) − ρ₀ sin θ(t))."""
        s = self.solver
        pj, live, pt, sign, _ = self._drive_positions()
        _, coef, fn = self._drive_terms
        F, F1 = s.jump_functions()
        rate, lever = SK.drive_factor(s.q, F, F1, pj, live, pt, sign, coef, fn)
        return float(rate), float(lever)

    def _step_powers(self, factor=None):
        """(drive power λ c_t, drive torque) now; ``factor``: the drive factor if known (it depends on q and t)."""
        s = self.solver
        row = self._drive_positions()[4]
        lam = float(s.lam[row]) if row >= 0 else 0.0
        rate, lever = self._drive_factor() if factor is None else factor
        self._damping_before = s.problem.arrays.d_coo
        return lam * rate, -lam * lever

    # ------------------------------------------------------------------ stepping

    def _kernel_arrays(self):
        """The compiled books' arguments for the current active set (its drive row, damping and load indices, the
        step's buffers), kept while the set is; None where the set's numbering is not the full one (then the books
        run in Python)."""
        p = self.solver.problem
        plan = self._plan
        if plan is not None and plan[0] is p:
            return plan[1]
        hit = self._kernel_cache.get(p.key, False)
        if hit is False:
            full = self.mbs.full
            hit = None
            if p.nq == full.nq and p.nc == full.nc:
                pj, live, pt, sign, row = self._drive_positions()
                _, coef, fn = self._drive_terms
                c = np.ascontiguousarray
                drive = (pj, live, pt, sign, c(coef, dtype=float), c(fn, dtype=np.int64), row)
                r, col, d = p.arrays.d_coo
                damping = (c(r, dtype=np.int64), c(col, dtype=np.int64), c(d, dtype=float))
                load_idx = self.load.kernel_indices(self.mbs)
                buffers = (np.empty(self.load.n_values), np.empty(p.nq), np.empty(p.nq))
                hit = SimpleNamespace(buffers=buffers, damping=damping, books=(
                    self.dt, *drive, *damping, *load_idx, self._Q, self._Q_prev, self.received_impulse,
                    c(p.active_modes, dtype=np.int64), c(p.lay.delta, dtype=np.int64), self._static),
                    jump=(*load_idx, *drive), mu=np.empty(p.nc), jump_held=None)
                hit.books_held = SK.hold(hit.books)     # (the kernels' fixed arguments, unboxed as one object)
            self._kernel_cache[p.key] = hit
        self._plan = (p, hit)
        return hit

    def advance(self, extra_force=None):
        """Advance [t, t + dt] with the held contact force and ``extra_force`` (modal). Generalized-α takes a load as
        its value at the step's end (second order for smooth loads; a force held over one step acts, in effect, as
        half in this step and half in the next)."""
        s = self.solver
        self._q_at = self._state_at = None  # q_static changes now
        problem, plan = s.problem, self._kernel_arrays()
        row = s.load_row() if plan is not None else None
        if row is not None:                 # one compiled call: the load row and the step's start
            extra = _NONE if extra_force is None else np.ascontiguousarray(extra_force, dtype=float)
            values, q0, v0 = plan.buffers
            self.q_static = np.empty(self._static.size)
            if extra.size not in (0, self.m) or not SK.structure_load_row(
                    self.held, extra, float(self.held_moment), self._static, self._omega2_static, self._loaded_modes,
                    self.q_static, values, self.load._values, row, self.load.columns, s.q, s.v, q0, v0):
                raise LoadError(f"the held contact force must be {self.m} finite modal values and a finite moment "
                                f"(extra_force shape {extra.shape})")
            self.mbs._load_values_t = None         # (as SetLoadValues: no cached row of the old values)
        else:
            f = self.held if extra_force is None else self.held + extra_force  # (held is never changed in place)
            self.q_static = f[self._static] / self._omega2_static
            modal = np.zeros(self.n_body)
            modal[self._loaded_modes] = f[self._loaded_modes]
            values = self.load.values(moment=self.held_moment, modal=modal)
            s.SetLoadValues(self.load, values)
            q0 = s.q.copy() if plan is not None else s.full_vector(s.q)
            v0 = s.v.copy()
        s.SolveSteps(1)
        if plan is not None and s.problem is problem:        # one compiled call for the step's books
            F, F1 = s.jump_functions()
            q_all, v_all = np.empty(self.m), np.empty(self.m)
            SK.structure_step_books_held(self._books, q0, v0, s.q, s.v, s.lam, F, F1, values, self.q_static, q_all,
                                         v_all, plan.books_held)
            self._damping_before = plan.damping
            self._state_at = (s.i, s.problem, q_all, v_all)      # for boundary_state, until a jump
        else:
            self._advance_books(q0, v0, values)
        self.held = np.zeros(self.m)
        self.held_moment = 0.0

    def _advance_books(self, q0, v0, values):
        """structure_step_books in Python, for a step whose active set changed or is not the full numbering."""
        s, h, B = self.solver, self.dt, self._books
        p0, tau0 = B[SK.POWER], B[SK.TORQUE]
        damping_before = self._damping_before
        p1, tau1 = self._step_powers()
        B[SK.POWER], B[SK.TORQUE] = p1, tau1
        B[SK.DRIVE_WORK] += 0.5 * h * (p0 + p1)
        B[SK.DRIVE_IMPULSE] += 0.5 * h * (tau0 + tau1)
        if v0.size == s.v.size:
            vm = 0.5 * (v0 + s.v)           # h v̄ᵀDv̄: exactly what the trapezoidal rule (ρ∞ = 1) dissipates
            B[SK.DAMPING] += h * _quadratic(s.problem.arrays.d_coo, vm)
        else:                               # the active set changed in the step: the trapezoid of the powers
            B[SK.DAMPING] += 0.5 * h * (_quadratic(damping_before, v0) + _quadratic(s.problem.arrays.d_coo, s.v))
        q1 = s.full_vector(s.q)
        Q = self.load.generalized(self.mbs, q1, values)
        # generalized-α samples the load at the step's end; its work over the step is the trapezoid of the loads
        # at both ends (exact at ρ∞ = 1 for the modal and force columns)
        B[SK.LOAD_WORK] += float((0.5 * (self._Q_prev + Q)) @ (q1 - q0))
        self._Q_prev[:] = Q                 # (in place: the compiled books hold these arrays)
        self.received_impulse += h * Q

    def apply_impulse(self, modal, moment):
        """A contact impulse now: ``modal`` (Φᵀ j, body frame) jumps the low modes' velocities and is held as a force
        over the next step on the others; ``moment`` (world, about the pin) is reacted by the drive at once."""
        modal = np.ascontiguousarray(modal, dtype=float)
        moment = float(moment)
        self._state_at = None               # q̇ changes
        s = self.solver
        plan = self._kernel_arrays()
        if modal.shape != (self.m,) or plan is None or self._wakes:     # (a variable basis may wake modes first)
            return self._apply_impulse_python(modal, moment)
        held = self.held.copy()
        F, F1 = s.jump_functions()
        kkt = s.jump_arrays()
        fixed = plan.jump_held
        if fixed is None or fixed[0] is not kkt:
            fixed = plan.jump_held = (kkt, SK.hold((self.received_impulse, self._low_c, self.dt, *kkt, s.jump_c_acc,
                                                    *plan.jump)))
        books, fixed, mu = self._books, fixed[1], plan.mu

        def run(*spec):                     # one compiled call: generalized impulse, jump, books
            return SK.structure_jump_held(books, held, modal, moment, s.q, s.v, s.a, s.acc, s.lam, F, F1, *spec, mu,
                                          fixed)

        if s.Jump(run) == SK.NOT_FINITE:
            raise LoadError(f"a contact impulse needs finite modal values and moment, got {modal!r}, {moment!r}")
        self.held = held
        self._damping_before = plan.damping

    def _apply_impulse_python(self, modal, moment):
        if modal.shape != (self.m,):
            raise LoadError(f"a contact impulse needs {self.m} modal values, got shape {modal.shape}")
        s, B = self.solver, self._books
        jump = self.load.values(moment=moment, modal=np.where(self.low, modal, 0.0)[:self.n_body])
        g = self.load.generalized(self.mbs, s.full_vector(s.q), jump)
        rate, lever = self._drive_factor()
        mu, work = s.ApplyImpulse(g)
        mu_drive = float(mu[self._drive_row])
        B[SK.DRIVE_WORK] += mu_drive * rate
        B[SK.DRIVE_IMPULSE] += -mu_drive * lever
        B[SK.IMPULSE_WORK] += work
        self.received_impulse += g
        self.held = self.held + np.where(self.low, 0.0, modal / self.dt)
        B[SK.POWER], B[SK.TORQUE] = self._step_powers((rate, lever))  # a jump changes q̇ only: the same drive factor

    def apply_force(self, modal, moment):
        """A force over the coming step (modal Φᵀ f and its world moment about the pin), on all modes."""
        self.held = self.held + np.asarray(modal, dtype=float)
        self.held_moment += float(moment)

    def numerical_dissipation(self, e0):
        """Energy the integrator lost since the structural energy was ``e0``: the books' remainder."""
        return self.drive_work + self.impulse_work + self.load_work - self.damping_dissipation - (self.energy() - e0)


def _quadratic(coo, v):
    """vᵀDv of a COO matrix (rows, cols, values)."""
    r, c, d = coo
    return float(SK.coo_quadratic(r, c, np.ascontiguousarray(d, dtype=float), np.ascontiguousarray(v, dtype=float)))


def _row_terms(c_lin, row):
    sel = c_lin["row"] == row
    return c_lin["j"][sel], c_lin["coef"][sel], c_lin["fn"][sel]
