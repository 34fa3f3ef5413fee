"""A solver that runs step by step, in the spirit of Exudyn's ``MainSolverImplicitSecondOrder``
(``InitializeSolver``, ``SolveSteps``, then the state between calls): for co-simulation, where a partner
(a DEM) writes loads for the coming step and applies impulses between steps.

>>> # solver = DynamicSolver(mbs, settings); solver.InitializeSolver()
>>> # solver.SetLoadValues(load, values); solver.SolveSteps(1); solver.ApplyImpulse(impulse)

It shares SolveDynamic's set-up and compiled loop (:func:`fncf_exu.system.main_system._prepare_run`,
``_compiled_inputs``, ``_compiled_loop``): the same integrator, basis, records and sensors; stepping in pieces
reproduces one SolveDynamic bitwise (tests/test_fncf_structure.py). ``_compiled_loop`` returns its final
(problem, q, v, a, acc, lam, i): after an active-set change its arrays are new ones, so a caller that goes on
stepping needs them.
"""
import time
from types import SimpleNamespace

import numpy as np
import scipy.linalg as la

from fncf_exu.errors import LoadError, SettingsError, SolverDivergenceError
from fncf_exu.solvers.generalized_alpha import State
from fncf_exu.system import main_system as ms

REFINEMENT_SWEEPS = 12          # sweeps of the cached (stale, rotated) KKT factor before refactoring
REFINEMENT_TOLERANCE = 1e-13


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
        else:
            s = run.state
            self._q, self._v, self._a, self._acc, self._lam = (np.array(x, dtype=float)
                                                               for x in (s.q, s.v, s.a, s.acc, s.lam))
            run.result.t[:] = run.times
        self._problem = run.problem
        self.i = 0                         # steps completed
        self._kkt = {}
        self._jacobian_index = {}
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
        and the auxiliary acceleration follows Δq̈ as after a step's projection.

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
        problem = self._problem
        A = problem.arrays
        g = impulse[A.keep_q]
        nq = problem.nq
        F = self.function_values()
        C = self._constraint_jacobian(problem, F)
        solve = self._kkt_solver(problem, C)
        x = solve(np.concatenate([g, np.zeros(problem.nc)]))
        dv, mu = x[:nq], x[nq:]
        v_old = self._v.copy()
        v_new = v_old + dv
        d_term = _acceleration_term_change(A, self.function_rates(), v_old, v_new)
        rhs = np.concatenate([-(problem.damping @ dv), -d_term])
        y = solve(rhs)
        da, dlam = y[:nq], y[nq:]
        c_acc = (1 - self.solver.alpha_f) / (1 - self.solver.alpha_m)
        self._v[:] = v_new
        self._a += da
        self._acc += c_acc * da
        self._lam += dlam
        mu_full = np.zeros(full.nc)
        mu_full[A.keep_c] = mu
        return mu_full, float(g @ (0.5 * (v_old + v_new)))

    def _constraint_jacobian(self, problem, F):
        """``problem.arrays.constraint_jacobian(F, q)`` (same sums in the same order) in one bincount over flat
        indices cached per active set (problem.key holds mbs.version)."""
        A, q = problem.arrays, self._q
        cq, cl = A.c_quad, A.c_lin
        flat = self._jacobian_index.get(problem.key)
        if flat is None:
            flat = self._jacobian_index[problem.key] = np.concatenate(
                [cq["row"] * A.nq + cq["j"], cq["row"] * A.nq + cq["k"], cl["row"] * A.nq + cl["j"]])
        w = np.concatenate([cq["coef"] * q[cq["k"]], cq["coef"] * q[cq["j"]], cl["coef"] * F[cl["fn"]]])
        return np.bincount(flat, w, minlength=A.nc * A.nq).reshape(A.nc, A.nq)

    def _kkt_solver(self, problem, C):
        """rhs ↦ [[M, Cᵀ], [C, 0]]⁻¹ rhs with an inverse cached per active set (small dense systems: matrix products,
        no LAPACK call overhead), rotated into the current frame where the equations are equivariant and refined
        against the exact matrix; re-inverted when refinement stalls."""
        nq, nc = problem.nq, problem.nc
        K = np.zeros((nq + nc, nq + nc))
        K[:nq, :nq], K[:nq, nq:], K[nq:, :nq] = problem.mass, C.T, C
        entry = self._kkt.get(problem.key)
        rotated = None
        if entry is not None:
            Kinv, frame0 = entry
            phi = problem.frame_angle(self._q) - frame0
            rotated = Kinv if phi == 0.0 or problem._px.size == 0 else _rotated(problem, Kinv, phi)

        def solve(rhs):
            nonlocal rotated
            if rotated is not None:
                tol = REFINEMENT_TOLERANCE * max(float(np.abs(rhs).max()), 1e-300)
                x = rotated @ rhs
                for _ in range(REFINEMENT_SWEEPS):
                    r = rhs - K @ x
                    if float(np.abs(r).max()) <= tol:
                        return x
                    x = x + rotated @ r
            Kinv = la.inv(K, check_finite=False)
            self._kkt[problem.key] = (Kinv, problem.frame_angle(self._q))
            self.solver.stats.projection_factorizations += 1
            rotated = Kinv
            return Kinv @ rhs

        return solve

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


def _rotated(problem, X, phi):
    """R X Rᵀ, R the matrix of ``problem.rotate(·, phi)`` on [q; λ] (rows, then columns, pair by pair)."""
    c, s = np.cos(phi), np.sin(phi)
    px, py = problem._px, problem._py
    Y = X.copy()
    xa, ya = X[px], X[py]
    Y[px], Y[py] = c * xa - s * ya, s * xa + c * ya
    xa, ya = Y[:, px], Y[:, py]
    Y[:, px], Y[:, py] = c * xa - s * ya, s * xa + c * ya
    return Y


def _acceleration_term_change(A, F1, v_old, v_new):
    """Δ(q̇ᵀH q̇ + 2 Ċ_q q̇) of a velocity jump (the ∂²c/∂t² and F'' q parts do not change)."""
    cq, cl = A.c_quad, A.c_lin
    quad = 2.0 * cq["coef"] * (v_new[cq["j"]] * v_new[cq["k"]] - v_old[cq["j"]] * v_old[cq["k"]])
    lin = cl["coef"] * (2.0 * F1[cl["fn"]] * (v_new[cl["j"]] - v_old[cl["j"]]))
    return np.bincount(np.concatenate([cq["row"], cl["row"]]), np.concatenate([quad, lin]), minlength=A.nc)
