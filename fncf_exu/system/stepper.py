"""A solver that runs step by step, in the spirit of Exudyn's ``MainSolverImplicitSecondOrder``
(``InitializeSolver``, ``SolveSteps``, then the state between calls): for co-simulation, where a partner
(a DEM) writes loads for the coming step and applies impulses between steps.

>>> # solver = DynamicSolver(mbs, settings); solver.InitializeSolver()
>>> # solver.SetLoadValues(load, values); solver.SolveSteps(1); solver.ApplyImpulse(impulse)

It shares SolveDynamic's set-up and compiled loop (:func:`fncf_exu.system.main_system._prepare_run`,
``_compiled_inputs``, ``_compiled_loop``): the same integrator, basis, records and sensors; stepping in pieces
reproduces one SolveDynamic bitwise (tests/test_fncf_structure.py). ``_compiled_loop`` returns its final
(problem, q, v, a, acc, lam, i): after an active-set change its arrays are new ones, so a caller that goes on
stepping needs them. ``SolveSteps(1)`` without basis decisions (a fixed basis) is that loop's kernel call for one
step with its arguments kept between calls (a co-simulation steps one step at a time: the loop's per-call set-up
cost more than the step); the impulse's jump is one compiled call (:mod:`fncf_exu.system.step_kernels`).
"""
import time
from types import SimpleNamespace

import numpy as np
import scipy.linalg as la

from fncf_exu.errors import LoadError, SettingsError, SolverDivergenceError
from fncf_exu.solvers.generalized_alpha import State
from fncf_exu.system import main_system as ms
from fncf_exu.system import step_kernels as SK
from fncf_exu.system.step_kernels import REFINEMENT_SWEEPS, REFINEMENT_TOLERANCE  # noqa: F401


class DynamicSolver:
    """Index-3 generalized-α on ``mbs`` (assembled), ``numberOfSteps`` steps of ``stepSize`` at most, run in
    pieces by :meth:`SolveSteps`. ``basis``: a :class:`~fncf_exu.solvers.basis.FixedBasis` (default) or
    :class:`~fncf_exu.solvers.basis.VariableBasis`."""

    def __init__(self, mbs, simulationSettings=None, basis=None):
        self.mbs, self.simulationSettings, self.basis = mbs, simulationSettings, basis
        self.run = None

    # ---- set-up ------------------------------------------------------------------------------
    def InitializeSolver(self):
        run = self.run = ms._prepare_run(self.mbs, self.simulationSettings, self.basis)
        self.basis = run.basis
        self.solver, self.result, self.h = run.solver, run.result, run.h
        if run.compiled:
            (self._q, self._v, self._a, self._acc, self._lam, self._selection, self._dwell,
             self._chunk) = ms._compiled_inputs(run.solver, run.basis, run.result, run.state, run.times, 0,
                                                run.checkpoints)
            self._in_kernel = ms._modal_load_table(run.basis, run.problem, run.tables, int(self._selection[0]),
                                                   run.result.delta.shape[1])
            _kernels().warm_up_held()      # the one-step path's kernels, loaded outside any timed loop
        else:
            s = run.state
            self._q, self._v, self._a, self._acc, self._lam = (np.array(x, dtype=float)
                                                               for x in (s.q, s.v, s.a, s.acc, s.lam))
            run.result.t[:] = run.times
        self._problem = run.problem
        self.i = 0                         # steps completed
        self.jump_c_acc = (1 - self.solver.alpha_f) / (1 - self.solver.alpha_m)   # Δaux = c Δq̈ (as a step's)
        t = run.tables
        self._rows_contiguous = t is not None and all(x.dtype == np.float64 and x.flags.c_contiguous
                                                      for x in (t.values, t.rates))
        self._kkt = {}
        self._kkt_matrix = None
        self._jump_cache = {}
        self._step_args = None
        self._jacobian_index = {}
        self._matrix_memo = None           # (problem, its matrix's cache key, the co-rotational flags): W = 0
        self._wall = 0.0
        return self

    def _require(self):
        if self.run is None:
            raise SettingsError("call InitializeSolver() before stepping the solver")

    # ---- the state ---------------------------------------------------------------------------
    @property
    def t(self):
        return self.run.t0 + self.i * self.h if self.i else self.run.t0

    @property
    def problem(self):
        return self._problem

    @property
    def active_modes(self):
        return self._problem.active_modes

    q = property(lambda self: self._q)
    v = property(lambda self: self._v)
    a = property(lambda self: self._a)
    acc = property(lambda self: self._acc)
    lam = property(lambda self: self._lam)

    def state(self):
        return State(self.t, self._q, self._v, self._a, self._acc, self._lam)

    def full_vector(self, x):
        """A coordinate vector of the current active set in the full numbering (dropped coordinates zero)."""
        out = np.zeros(self.mbs.full.nq)
        out[self._problem.arrays.keep_q] = x
        return out

    def multipliers(self, rows):
        """λ of full-numbering constraint rows ``rows`` (0 for rows of inactive modes)."""
        pos = self._problem.arrays.cmap[np.asarray(rows, dtype=np.int64)]
        return np.where(pos >= 0, self._lam[np.maximum(pos, 0)], 0.0)

    def function_rates(self):
        """F'(t) of every time function at the current time (tabulated on the step grid)."""
        if self.i and self.run.tables is not None:
            return self.run.tables.rates[self.i - 1]
        return self.mbs.function_rates(self.t)

    def function_values(self):
        if self.i and self.run.tables is not None:
            return self.run.tables.values[self.i - 1]
        return self.mbs.function_values(self.t)

    # ---- loads written from outside -----------------------------------------------------------
    def SetLoadValues(self, load, values):
        """The columns of ``load`` (an item with ``columns``, e.g. LoadBodyExternal) for the coming step: written
        into its tabulated row (the row of the step that ends at t + h) and into the item."""
        self._require()
        values = np.asarray(values, dtype=float)
        if not np.isfinite(values).all():
            raise LoadError(f"external load values must be finite, got {values!r}")
        load.set(values)
        if self.run.tables is not None and self.i < self.run.n_steps:
            tables = self.run.tables
            tables.values[self.i, load.columns] = values
            if tables.modal_loads.shape[0] == tables.values.shape[0]:
                tables.modal_loads[self.i] = tables.values[self.i] @ self._problem.modal_patterns
        self.mbs._load_values_t = None

    def load_row(self):
        """The tabulated row (a view) that :meth:`SetLoadValues` writes for the coming step; None where it would
        write more than the row (no table, past the end, or the predictive basis' modal load table)."""
        run = self.run
        tables = run.tables if run is not None else None
        if tables is None or self.i >= run.n_steps or tables.modal_loads.shape[0] == tables.values.shape[0]:
            return None
        return tables.values[self.i]

    # ---- stepping ----------------------------------------------------------------------------
    def SolveSteps(self, n=1):
        """Advance n steps (the basis may change the active set in between); returns the time reached."""
        self._require()
        run = self.run
        end = self.i + int(n)
        if end > run.n_steps:
            raise SettingsError(f"SolveSteps({n}) runs past the last of timeIntegration.numberOfSteps="
                                f"{run.n_steps} steps (completed {self.i})")
        start = time.perf_counter()
        if n == 1 and self._single_step_ready():
            self.mbs._run_table = (run.times, run.tables.values)
            try:
                self._single_step()
            except (SolverDivergenceError, LoadError) as err:
                self.result.store_sensors()
                err.partial_result = self.result
                raise
            finally:
                self.mbs._run_table = None
                self.mbs._load_values_t = None
                self._wall += time.perf_counter() - start
            return self.t
        mbs = self.mbs
        mbs._run_table = (run.times, run.tables.values) if run.tables is not None else None
        try:
            if run.compiled:
                tables = run.tables
                if tables.error is not None and end < tables.n_valid:
                    tables = SimpleNamespace(**{**vars(tables), "error": None})
                n_run = min(end, tables.n_valid)
                loop = ms._variable_loop if self._in_kernel else ms._compiled_loop
                (self._problem, self._q, self._v, self._a, self._acc, self._lam, i) = loop(
                    mbs, self.solver, self.basis, self.result, self._problem, run.times, tables, self.h, None, start,
                    run.checkpoints, self._q, self._v, self._a, self._acc, self._lam, self._selection, self._dwell,
                    self._chunk, self.i, n_run, run.n_steps)
                self.i = i
            else:
                state = State(self.t, self._q, self._v, self._a, self._acc, self._lam)
                self._problem, state = ms._run_stepwise(mbs, self.solver, self.basis, self.result, self._problem,
                                                        state, run.t0, self.h, end, None, start, self.i,
                                                        run.checkpoints)
                self._q, self._v, self._a, self._acc, self._lam = state.q, state.v, state.a, state.acc, state.lam
                self.i = end
        except (SolverDivergenceError, LoadError) as err:
            self.result.store_sensors()
            err.partial_result = self.result
            raise
        finally:
            mbs._run_table = None
            mbs._load_values_t = None
            self._wall += time.perf_counter() - start
        return self.t

    def _single_step_ready(self):
        """The one-step path applies: the compiled engine with no basis decisions (no SELECT) and no checkpoint,
        the step's loads valid."""
        run = self.run
        if not run.compiled or self._in_kernel or self._selection[0] != 0 or run.checkpoints.every_steps:
            return False
        tables = run.tables
        return self.i + 1 < tables.n_valid or (tables.error is None and self.i + 1 <= tables.n_valid)

    def _single_step(self):
        """One step of :func:`~fncf_exu.system.main_system._compiled_loop` (the same kernel call, refresh and
        error handling) with the kernel's arguments kept between steps: a co-simulation steps one step at a
        time, and the loop's per-call set-up would cost more than the step."""
        kernels = _kernels()
        run, solver, problem, i = self.run, self.solver, self._problem, self.i
        tables, times, h, result = run.tables, run.times, self.h, self.result
        fresh_needed = False
        while True:
            Jinv, frame0, fresh = self._step_matrix(problem, times[i], fresh_needed)
            args = self._step_args
            if (args is None or args[0] is not problem or args[1] is not Jinv or args[2] != frame0
                    or args[3] != fresh):
                args = self._step_args = self._make_step_args(problem, Jinv, frame0, fresh)
            _, _, _, _, P, group, px, py, ints, floats, basis, bound, rec, dropped, projection = args
            # the projection's columns are cached per set: their tuple, and the kernel's arguments held natively
            # with it (one object to unbox per call, not ~80 arrays), are rebuilt only when the cache's entry is
            if projection is None or solver.cache.get((problem.key, "projection-columns")) is not projection[0]:
                projection = (None, ms._projection_data(solver, problem, times[i], self._q, tables), None)
                if problem._rot[0] >= 0 and projection[1][-2][0]:
                    held = kernels.held_arguments(P, tables.values, times, Jinv, group, px, py, ints, floats,
                                                  self._selection, basis, bound, rec, projection[1])
                    projection = (solver.cache.get((problem.key, "projection-columns")), projection[1], held)
                    self._step_args = args[:-1] + (projection,)
            kernel_start = time.perf_counter()
            if projection[2] is not None:
                status, i_ret, iterations, norms, self._selection[3] = kernels.integrate_held(
                    projection[2], self._q, self._v, self._a, self._acc, self._lam, i, i + 1)
            else:
                status, i_ret, iterations, norms, self._selection[3] = kernels.integrate(
                    self._q, self._v, self._a, self._acc, self._lam, P, tables.values, times, Jinv, group, px, py,
                    ints, floats, self._selection, basis, bound, rec, i, i + 1, projection[1])
            solver.stats.stepping_time_s += time.perf_counter() - kernel_start
            if dropped:
                ms._store_records(result, problem, rec, i, i_ret)
            solver.stats.newton_iterations += iterations
            solver.stats.factorizations += int(norms[3])
            solver.stats.jacobian_updates += int(norms[3])
            if status == kernels.DONE:
                solver.stats.steps += 1
                result.completed = self.i = i + 1
                return
            if status == kernels.REFRESH or (status == kernels.NOT_CONVERGED and not fresh):
                fresh_needed = True
                continue
            ms._raise_status(solver, status, norms, i, times, problem)

    def _step_matrix(self, problem, t1, fresh_needed):
        """:meth:`_loop_matrix`; where its matrix carries no co-rotational rate (no driven frame under the
        co-rotational drive: W = 0), compiled_matrix's cache hit is taken here without its per-call work (the
        rounding of W, ~3 µs of a DEM step)."""
        solver = self.solver
        ga = solver.alpha_settings
        flags = (ga.corotationalDrive, ga.corotationalFrame)
        memo = self._matrix_memo
        if not fresh_needed and memo is not None and memo[0] is problem and memo[2] == flags:
            cached = solver.cache.get(memo[1])
            if cached is not None and (cached[2] if len(cached) > 2 else 0.0) == 0.0:
                solver.stats.cache_hits += 1
                return cached[0], cached[1], False
        out = self._loop_matrix(problem, t1, fresh_needed)
        self._matrix_memo = ((problem, (problem.key, self.h, "inverse"), flags)
                             if problem.corotational_ints(ga)[0] != 2 else None)
        return out

    def _loop_matrix(self, problem, t1, fresh_needed):
        """solver.compiled_matrix as _compiled_loop asks for it (with the co-rotational rate its matrix carries,
        where the system has one: main_system._matrix_rate)."""
        rate = getattr(ms, "_matrix_rate", None)
        if rate is None:
            return self.solver.compiled_matrix(problem, self.h, t1, self._q, self._lam, fresh_needed)
        return self.solver.compiled_matrix(problem, self.h, t1, self._q, self._lam, fresh_needed,
                                           rate(self.solver, problem, t1, self.h))

    def _make_step_args(self, problem, Jinv, frame0, fresh):
        """The fixed arguments of the compiled loop's kernel call (as _compiled_loop builds them; the bitwise
        test of tests/test_fncf_structure.py holds the two together)."""
        solver, nt = self.solver, self.solver.newton
        h, ga = self.h, solver.alpha_settings
        corot = (problem.corotational_ints(ga) if hasattr(problem, "corotational_ints")
                 else [bool(ga.corotationalFrame and problem.free_frame)])
        ints = np.array([problem._rot[0], problem._rot[1], nt.maxIterations, fresh, *corot], dtype=np.int64)
        floats = solver.kernel_floats(h, frame0, ms.CONVERGED_CONSTRAINTS)
        rec = ms._record_data(self.result, problem)
        dropped = bool(self.result.q_index.size and np.any(rec[5] < 0))
        return (problem, Jinv, frame0, fresh, problem.kernel_data(), problem.group, problem._px, problem._py, ints,
                floats, problem.basis_data(self._dwell, self.run.tables.modal_loads),
                problem.bound_data(solver.deflection_limits), rec, dropped, None)

    def FinalizeSolver(self):
        """Records and sensors of the steps so far (``mbs.GetSensorStoredData``); returns the Result."""
        self._require()
        self.result.info = ms._info(self.solver, self.basis, self._wall)
        self.result.store_sensors()
        return self.result

    # ---- impulses ----------------------------------------------------------------------------
    def ApplyImpulse(self, impulse, activate=True):
        """A generalized impulse ``impulse`` (full numbering, e.g. Bᵀ j of a world impulse j at body points: FNCF
        positions are linear in q) at the current time: Δq̇ = Π M⁻¹ impulse with Π the mass-orthogonal projection
        onto the velocity constraints, i.e. [[M, C_qᵀ], [C_q, 0]] [Δq̇; μ] = [impulse; 0]; μ are the constraint
        impulses. Then (q̈, λ) are made consistent again (M Δq̈ + C_qᵀ Δλ = −D Δq̇, C_q Δq̈ = −Δ(q̇ᵀHq̇ + 2 Ċ_q q̇))
        and the auxiliary acceleration follows Δq̈ as after a step's projection (:func:`~fncf_exu.system.
        step_kernels.kkt_jump`).

        With a variable basis and ``activate``, inactive modes the impulse would give more than the basis'
        threshold of energy are activated first (a velocity jump is no load: the predictive rule cannot see it).
        Returns (μ in full row numbering, the impulse's work on the body impulse·(q̇⁻ + q̇⁺)/2)."""
        self._require()
        impulse = np.asarray(impulse, dtype=float)
        full = self.mbs.full
        if impulse.shape != (full.nq,) or not np.all(np.isfinite(impulse)):
            raise LoadError(f"impulse must be {full.nq} finite values (full numbering), got shape {impulse.shape}")
        if activate:
            self._activate_for(impulse)
        A = self._problem.arrays
        g = np.ascontiguousarray(impulse[A.keep_q])
        mu = np.empty(self._problem.nc)
        F, F1 = self.jump_functions()
        arrays, c_acc = self.jump_arrays(), self.jump_c_acc
        work = [0.0]

        def run(*spec):
            code, work[0] = SK.kkt_jump(self._q, self._v, self._a, self._acc, self._lam, g, F, F1, *arrays, *spec[:-1],
                                        c_acc, spec[-1], mu)
            return code

        self.Jump(run)
        mu_full = np.zeros(full.nc)
        mu_full[A.keep_c] = mu
        return mu_full, float(work[0])

    def jump_functions(self):
        """(F, F') now as contiguous arrays: the time functions a jump kernel reads."""
        tables = self.run.tables
        if self.i and tables is not None and self._rows_contiguous:
            return tables.values[self.i - 1], tables.rates[self.i - 1]
        c = np.ascontiguousarray
        return c(self.function_values(), dtype=float), c(self.function_rates(), dtype=float)

    def jump_arrays(self):
        """The current active set's arrays of :func:`~fncf_exu.system.step_kernels.kkt_jump` (M, D, the constraint
        rows, the frame's coordinate pairs), cached per set."""
        problem = self._problem
        hit = self._jump_cache.get(problem.key)
        if hit is None:
            A, c = problem.arrays, np.ascontiguousarray
            cq, cl = A.c_quad, A.c_lin
            i64 = np.int64
            hit = self._jump_cache[problem.key] = (
                c(problem.mass, dtype=float), c(problem.damping, dtype=float), c(cq["row"], dtype=i64),
                c(cq["j"], dtype=i64), c(cq["k"], dtype=i64), c(cq["coef"], dtype=float), c(cl["row"], dtype=i64),
                c(cl["j"], dtype=i64), c(cl["coef"], dtype=float), c(cl["fn"], dtype=i64),
                c(problem._px, dtype=i64), c(problem._py, dtype=i64))
        return hit

    def Jump(self, run):
        """Runs a jump kernel ``run(inv1, phi1, fresh1, inv2, phi2, fresh2, reuse2, K) → code`` (the solves of
        :func:`~fncf_exu.system.step_kernels.kkt_jump`) with the KKT inverse cached per active set, rotated into the
        current frame where the equations are equivariant and refined against the exact matrix K (small dense
        systems: matrix products, no LAPACK call per jump). A stale solve leaves the state untouched: K is
        re-inverted and the kernel runs again, the solves before the stale one repeating what they did. Returns the
        kernel's last code (JUMP_DONE, or its own)."""
        problem = self._problem
        n = problem.nq + problem.nc
        K = self._kkt_matrix
        if K is None or K.shape[0] != n:
            K = self._kkt_matrix = np.empty((n, n))
        entry = self._kkt.get(problem.key)
        spec1 = (_NO_INVERSE, 0.0, False) if entry is None else (entry[0], _frame_angle(problem, self._q) - entry[1],
                                                                 False)
        spec2, reuse = (_NO_INVERSE, 0.0, False), True
        while True:
            code = run(*spec1, *spec2, reuse, K)
            if code not in (SK.FIRST_SOLVE_STALE, SK.SECOND_SOLVE_STALE):
                return code
            Kinv = np.ascontiguousarray(la.inv(K, check_finite=False))
            self._kkt[problem.key] = (Kinv, _frame_angle(problem, self._q))
            self.solver.stats.projection_factorizations += 1
            if code == SK.FIRST_SOLVE_STALE:       # the second solve then refines with it
                spec1, reuse = (Kinv, 0.0, True), True
            else:
                spec2, reuse = (Kinv, 0.0, True), False

    def _activate_for(self, impulse):
        basis, problem = self.basis, self._problem
        body = problem.body
        if body is None or not hasattr(basis, "threshold_abs") or problem.active_modes.size == body.m:
            return
        mbs = self.mbs
        start = mbs.coordinate_index(mbs.basis_body)[0]
        full_lay = body.layout(None)
        rho = self.full_vector(self._q)[start + full_lay.rho]
        gam = impulse[start + full_lay.gamma_full].reshape(body.m, body.r)
        p = impulse[start + full_lay.delta_full] + gam @ rho          # tangent (modal) impulse per mode
        lay = problem.lay
        total = float(np.sum(0.5 * self._v[lay.delta] ** 2 + 0.5 * (body.omega[problem.active_modes]
                                                                        * self._q[lay.delta]) ** 2))
        threshold = max(basis.threshold_abs, basis.threshold_rel * total)
        is_active = np.zeros(body.m, dtype=bool)
        is_active[problem.active_modes] = True
        wake = np.flatnonzero(~is_active & (0.5 * p * p > threshold))
        if not wake.size:
            return
        is_active[wake] = True
        if hasattr(basis, "dwell_until"):
            until = self.t + np.maximum(basis.dwell_periods * 2 * np.pi / body.omega[wake], basis.dwell_time)
            basis.dwell_until[wake] = np.maximum(basis.dwell_until[wake], until)
        basis.reactivations += 1
        basis._restart = {}                       # a struck mode starts from rest; the jump gives its velocity
        new_problem, state = ms._change_active_set(mbs, problem, self.state(), np.flatnonzero(is_active), basis)
        self._problem = new_problem
        self._q, self._v, self._a, self._acc, self._lam = (np.array(x, dtype=float)
                                                           for x in (state.q, state.v, state.a, state.acc, state.lam))


_NO_INVERSE = np.zeros((0, 0))


def _frame_angle(problem, q):
    """problem.frame_angle(q) (the same arctan2 of the same values) without np.real's overhead."""
    c, s = problem._rot
    return float(np.arctan2(q[s], q[c])) if c >= 0 else 0.0


def _kernels():
    """fncf_exu.solvers.kernels, imported on first use (as main_system does)."""
    global _KERNELS
    if _KERNELS is None:
        from fncf_exu.solvers import kernels
        _KERNELS = kernels
    return _KERNELS


_KERNELS = None

