"""Index-3 generalized-α for M q̈ + f_int(q, λ, t) = 0, c(q, t) = 0 (SPEC §5).

The physics enters as a *problem* object (see :class:`fncf_exu.system.AssembledProblem`):

- ``mass``: constant (nq × nq) matrix, may be singular;
- ``residual(t, q, a, lam, v)``: M a + D v + K q + C_qᵀ λ − Q(q, t); ``damping``: the constant D;
- ``constraints(t, q)``: c(q, t);
- ``jacobians(t, q, lam)``: (K_t, C_q) with K_t = ∂(K q + C_qᵀ λ − Q)/∂q;
- ``acceleration_constraint_term(t, q, v)``: c̈ − C_q q̈;
- ``frame_angle(q)`` and ``rotate(x, phi)``: the equations are invariant under a rotation of the
  frame about z, so a factorisation made at one frame angle serves any other after rotating
  the right-hand side (stacked [q; λ]) into its frame;
- ``key``: hashable identity of the equations' structure (active set), for the factorisation cache.

State is a small dataclass; the stepper returns a new one.
"""
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import scipy.linalg as la

from fncf_exu.errors import SettingsError, SolverDivergenceError


@dataclass(frozen=True)
class State:
    t: float
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray        # q̈
    acc: np.ndarray      # generalized-α auxiliary acceleration
    lam: np.ndarray
    constraint_residual: float = float("nan")   # max-norm of c(q) at the converged step


@dataclass
class NewtonSettings:
    relativeTolerance: float = 1e-10
    absoluteTolerance: float = 1e-15   # on position-level increments; flexible amplitudes are ~1e-4
    maxIterations: int = 25
    useModifiedNewton: bool = True
    modifiedNewtonContractivity: float = 0.3   # refresh the Jacobian when an iteration contracts less
    constraintTolerance: float = 1e-10         # a converged step must satisfy |c|∞ below this, or it failed

    def validate(self):
        for name in ("relativeTolerance", "absoluteTolerance", "modifiedNewtonContractivity", "constraintTolerance"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise SettingsError(f"newton.{name} must be finite and > 0, got {value!r}")
        if int(self.maxIterations) < 1:
            raise SettingsError(f"newton.maxIterations must be >= 1, got {self.maxIterations!r}")


@dataclass
class GeneralizedAlphaSettings:
    spectralRadius: float = 0.9
    computeInitialAccelerations: bool = True
    # SPEC §10: after each converged step, project q̇ onto C_q q̇ + c_t = 0 and (q̈, λ) onto c̈ = 0 in the mass
    # metric, and rebuild the auxiliary acceleration from q̈. False: the plain index-3 scheme (unstable for
    # ρ∞ > 1 − 1.46 Ω h when constraint directions turn), kept for comparison.
    projectVelocityAcceleration: bool = True
    projectionRefinementSweeps: int = 2     # extra sweeps with the cached (stale, rotated) inverse
    projectMultipliers: bool = True         # also correct λ (M Δq̈ + C_qᵀ Δλ = 0)
    # SPEC §10 free spin: the Newmark/α relations of each step act in a frame turning at the body's own spin W
    # (from q, q̇ at the step start) on the rotating coordinate pairs; the state stays inertial. A pure spin is then
    # a fixed point (no numerical loss of ω at ρ∞ < 1). Only where the frame rotation is free (no
    # PrescribedRotation): driven systems take the landed path (W = 0) bitwise unchanged. False: the landed scheme.
    corotationalFrame: bool = True
    # The same for a driven frame (one PrescribedRotation), W = the drive's θ̇ at the step's end: the Newmark/α
    # relations are then exact for the prescribed rigid rotation and the constraint directions do not turn in that
    # frame (SPEC §10: no coupling of the spurious mode). It is a different second-order discretisation of the
    # rotation, so it is used only where the projection alone falls short: from |θ̇|h ≥ corotationalDriveThreshold
    # (rad per step) on. Below it the step keeps W = 0 (the landed relations with the projection): there the
    # projection alone leaves the 3d form's tilt pair a growth of 0.166 (Ωh)³ per step at ρ∞ 0 (0.042 at 0.9;
    # ≤ 5.6e-10 below 1.5e-3, tools/stability_map.py), and rotor-cyclic (Ωh ≤ 1.05e-3) stays as it was; above it
    # the projection alone grows by up to 0.36 per step (compact, 10 modes, dt 1e-3, ≥ 5000 rpm). 0: always;
    # corotationalDrive False: never.
    corotationalDrive: bool = True
    corotationalDriveThreshold: float = 1.5e-3

    def validate(self):
        self.coefficients()
        thr = self.corotationalDriveThreshold
        if not (isinstance(thr, (int, float, np.floating, np.integer)) and not isinstance(thr, bool)
                and np.isfinite(thr) and thr >= 0):
            raise SettingsError(f"generalizedAlpha.corotationalDriveThreshold must be finite and >= 0 (rad per step), "
                                f"got {thr!r}")
        sweeps = self.projectionRefinementSweeps
        if not (isinstance(sweeps, (int, np.integer)) and 0 <= sweeps <= 10):
            raise SettingsError(f"generalizedAlpha.projectionRefinementSweeps must be an integer in [0, 10], "
                                f"got {sweeps!r}")

    def coefficients(self):
        rho = self.spectralRadius
        if not (np.isfinite(rho) and 0.0 <= rho <= 1.0):
            raise SettingsError(f"generalizedAlpha.spectralRadius must lie in [0, 1], got {rho!r}")
        # Chung–Hulbert in the Arnold–Brüls form
        alpha_m = (2 * rho - 1) / (rho + 1)
        alpha_f = rho / (rho + 1)
        gamma = 0.5 + alpha_f - alpha_m
        beta = 0.25 * (gamma + 0.5) ** 2
        return alpha_m, alpha_f, gamma, beta


@dataclass
class SolverStatistics:
    steps: int = 0
    newton_iterations: int = 0
    jacobian_updates: int = 0
    factorizations: int = 0
    cache_hits: int = 0
    projection_factorizations: int = 0
    stepping_time_s: float = 0.0        # inside the compiled step kernels: the steps without the run's set-up


class FactorizationCache:
    """Bounded LRU of LU factors, one per (problem key, h)."""

    def __init__(self, max_entries=16):
        self.max_entries = max_entries
        self._entries = OrderedDict()

    def get(self, key):
        entry = self._entries.get(key)
        if entry is not None:
            self._entries.move_to_end(key)
        return entry

    def put(self, key, value):
        self._entries[key] = value
        self._entries.move_to_end(key)
        while len(self._entries) > self.max_entries:
            self._entries.popitem(last=False)

    def __len__(self):
        return len(self._entries)


class GeneralizedAlpha:
    """Index-3 generalized-α with (modified) Newton on (q̈, λ).

    The constraint rows are multiplied by β' = (1−α_m)/(β h² (1−α_f)) in the residual and the
    Jacobian alike, which makes every block of the iteration matrix O(1) in h.
    """

    def __init__(self, alpha_settings=None, newton=None, cache_entries=16, engine="numba"):
        if engine not in ("numba", "numpy"):
            raise SettingsError(f"unknown engine {engine!r}; choose 'numba' or 'numpy'")
        self.engine = engine
        self.alpha_settings = alpha_settings or GeneralizedAlphaSettings()
        self.newton = newton or NewtonSettings()
        self.newton.validate()
        self.alpha_m, self.alpha_f, self.gamma, self.beta = self.alpha_settings.coefficients()
        self.cache = FactorizationCache(cache_entries)
        self.stats = SolverStatistics()

    # ---- initial state -----------------------------------------------------------------------
    def initial_state(self, problem, t, q, v):
        nc = problem.nc
        lam = np.zeros(nc)
        a = np.zeros_like(q)
        if self.alpha_settings.computeInitialAccelerations:
            Kt, Cq = problem.jacobians(t, q, lam)
            rhs_q = -problem.residual(t, q, np.zeros_like(q), lam, v)   # Q − K q − D v at λ = 0
            rhs_c = -problem.acceleration_constraint_term(t, q, v)
            A = np.block([[problem.mass, Cq.T], [Cq, np.zeros((nc, nc))]])
            sol = la.solve(A, np.concatenate([rhs_q, rhs_c]))
            a, lam = sol[:q.size], sol[q.size:]
            if not np.all(np.isfinite(sol)):
                raise SolverDivergenceError(f"initial accelerations are not finite at t={t!r}", step=0, time=t)
        return State(t, q.copy(), v.copy(), a, a.copy(), lam)

    # ---- one step ----------------------------------------------------------------------------
    def step(self, problem, state, h, step_index=None, t1=None):
        """One step to ``t1`` (default state.t + h; pass it to avoid summing round-off)."""
        am, af, gm, bt = self.alpha_m, self.alpha_f, self.gamma, self.beta
        t1 = state.t + h if t1 is None else t1
        beta_p = (1 - am) / (bt * h * h * (1 - af))        # ∂a/∂q along the step
        gamma_p = gm / (bt * h)                             # ∂v/∂q
        c_acc = (1 - af) / (1 - am)
        W = self.corotational_rate(problem, state, t1, h)
        if W != 0.0:
            q_base, v_base, acc_base, a = self._corotational_bases(problem, state, h, W)
        else:
            acc_base = (af * state.a - am * state.acc) / (1 - am)
            q_base = state.q + h * state.v + h * h * (0.5 - bt) * state.acc
            v_base = state.v + h * (1 - gm) * state.acc
            a = state.a.copy()

        lam = state.lam.copy()
        nq = a.size
        if self.engine == "numba" and hasattr(problem, "kernel_data"):
            return self._step_compiled(problem, state, h, step_index, t1, a, lam, q_base, v_base, acc_base,
                                       c_acc, beta_p, W)

        def unpack(u):
            """(q, q̇, acc, q̈) of the Newton unknown (q̈, or ÿ of the turning frame when W ≠ 0)."""
            if W != 0.0:
                return self._corotational_unpack(problem, u, q_base, v_base, acc_base, h, W, c_acc)
            acc = acc_base + c_acc * u
            return q_base + h * h * bt * acc, v_base + h * gm * acc, acc, u

        q, v, acc, a_in = unpack(a)
        key = (problem.key, h)
        cached = self.cache.get(key) if self.newton.useModifiedNewton else None
        lu = None
        if cached is not None:
            lu, frame_angle = cached
            self.stats.cache_hits += 1
        fresh = False
        err_prev = np.inf
        norms = []
        for iteration in range(1, self.newton.maxIterations + 1):
            r = problem.residual(t1, q, a_in, lam, v)
            g = problem.constraints(t1, q)
            rhs = -np.concatenate([r, beta_p * g])
            if not np.all(np.isfinite(rhs)):
                raise self._diverged("residual is not finite", step_index, t1, norms, problem)
            exact_corot = W != 0.0 and not self.newton.useModifiedNewton
            if lu is None:
                J = self._iteration_matrix(problem, t1, q, lam, beta_p)
                if exact_corot:         # ∂(x, ẋ, ẍ)/∂ÿ of the turning frame: exact Newton (complex-step maps)
                    J = self._corotational_matrix(problem, J, h, W, beta_p, c_acc)
                lu = la.lu_factor(J, check_finite=False)
                frame_angle = problem.frame_angle(q)
                self.stats.factorizations += 1
                if self.newton.useModifiedNewton:
                    self.cache.put(key, (lu, frame_angle))
                fresh = True
            # the equations are equivariant under a rotation of the frame: J(θ) = T J(θ₀) Tᵀ
            phi = 0.0 if exact_corot else problem.frame_angle(q) - frame_angle
            dx = problem.rotate(la.lu_solve(lu, problem.rotate(rhs, -phi), check_finite=False), phi)
            da, dlam = dx[:nq], dx[nq:]
            if W != 0.0 and not exact_corot:   # ∂q/∂ÿ ≈ h²βc R(Wh): the W = 0 matrix as a modified-Newton matrix
                da = self._rotate_pairs(problem, da, -W * h)
            a = a + da
            lam = lam + dlam
            q, v, acc, a_in = unpack(a)
            err = self._increment_error(da / beta_p, q, problem.group)
            norms.append((float(np.max(np.abs(r))), float(np.max(np.abs(g))), float(err)))
            self.stats.newton_iterations += 1
            if not np.isfinite(err):
                raise self._diverged("Newton increment is not finite", step_index, t1, norms, problem)
            if err <= 1.0 and norms[-1][1] <= 0.1 * self.newton.constraintTolerance:
                break
            contraction = err / err_prev
            err_prev = err
            if not self.newton.useModifiedNewton:
                lu = None
            elif contraction > self.newton.modifiedNewtonContractivity:
                if not fresh:
                    lu, err_prev = None, np.inf    # stale Jacobian: refresh at the current iterate
                elif contraction > 1.0 and err > 1.0 / self.newton.relativeTolerance:
                    raise self._diverged("Newton iteration diverges with a fresh Jacobian",
                                         step_index, t1, norms, problem)
        else:
            raise self._diverged(f"Newton did not converge in {self.newton.maxIterations} iterations",
                                 step_index, t1, norms, problem)
        residual = float(np.max(np.abs(problem.constraints(t1, q))))
        if not residual <= self.newton.constraintTolerance:
            raise self._diverged(f"converged increments but constraint residual {residual:.3e} > "
                                 f"newton.constraintTolerance={self.newton.constraintTolerance:g} (the solution "
                                 f"is running away)", step_index, t1, norms, problem)
        self.stats.steps += 1
        a = a_in
        if self.alpha_settings.projectVelocityAcceleration and problem.nc:
            v, a, acc, lam = self.project_state(problem, t1, q, v, a, acc, lam, c_acc)
        return State(t1, q, v, a, acc, lam, residual)

    # ---- the co-rotational step (SPEC §10 free spin) ------------------------------------------------------
    def corotational_rate(self, problem, state, t1=None, h=None):
        """W: the free frame's spin at the step start, a driven frame's θ̇(t1) (0: the landed scheme)."""
        if self.alpha_settings.corotationalDrive and getattr(problem, "driven_frame", False) and t1 is not None:
            return self.driven_rate(problem.drive_rate(t1), h)
        if not (self.alpha_settings.corotationalFrame and getattr(problem, "free_frame", False)):
            return 0.0
        c, s = problem._rot
        if c < 0:
            return 0.0
        q, v = state.q, state.v
        return (q[c] * v[s] - q[s] * v[c]) / (q[c] * q[c] + q[s] * q[s])

    def driven_rate(self, W, h):
        """The driven frame's W as a step uses it: θ̇, or 0 below corotationalDriveThreshold (kernels.integrate
        applies the same rule)."""
        return W if h is None or abs(W) * h >= self.alpha_settings.corotationalDriveThreshold else 0.0

    def kernel_floats(self, h, frame0, converged_constraints):
        """The floats of kernels.newton_step / kernels.integrate (see there)."""
        nt = self.newton
        return np.array([h, (1 - self.alpha_f) / (1 - self.alpha_m), self.beta, self.beta_prime(h), self.gamma,
                         frame0, nt.relativeTolerance, nt.absoluteTolerance, nt.modifiedNewtonContractivity,
                         self.gamma / (self.beta * h), converged_constraints * nt.constraintTolerance,
                         self.alpha_m, self.alpha_f, self.alpha_settings.corotationalDriveThreshold])

    @staticmethod
    def _q_pairs(problem):
        sel = (problem._px < problem.nq) & (problem._py < problem.nq)
        return problem._px[sel], problem._py[sel]

    def _rotate_pairs(self, problem, x, phi):
        px, py = self._q_pairs(problem)
        c, s = np.cos(phi), np.sin(phi)
        out = x.copy()
        out[px], out[py] = c * x[px] - s * x[py], s * x[px] + c * x[py]
        return out

    def _jw(self, problem, x, W):
        """W J x on the pairs, J (x, y) = (−y, x); and W² P x (P: the pairs' identity)."""
        px, py = self._q_pairs(problem)
        j, p = np.zeros_like(x), np.zeros_like(x)
        j[px], j[py] = -W * x[py], W * x[px]
        p[px], p[py] = W * W * x[px], W * W * x[py]
        return j, p

    def _corotational_bases(self, problem, state, h, W):
        """(q_base, v_base, acc_base, ÿ_n) in the frame turning at W, anchored at t_n: y = q, ẏ = q̇ − WJq,
        ÿ = q̈ − 2WJẏ + W²y, acc alike."""
        am, af, gm, bt = self.alpha_m, self.alpha_f, self.gamma, self.beta
        y = state.q
        yd = state.v - self._jw(problem, y, W)[0]
        jyd, py_ = self._jw(problem, yd, W)[0], self._jw(problem, y, W)[1]
        ydd = state.a - 2 * jyd + py_
        accy = state.acc - 2 * jyd + py_
        return (y + h * yd + h * h * (0.5 - bt) * accy, yd + h * (1 - gm) * accy, (af * ydd - am * accy) / (1 - am),
                ydd)

    def _corotational_unpack(self, problem, u, q_base, v_base, acc_base, h, W, c_acc):
        """(q, q̇, acc, q̈), inertial, of u = ÿ_{n+1}: x = R(Wh) y, ẋ = R(ẏ + WJy), ẍ = R(ÿ + 2WJẏ − W²y)."""
        acc1 = acc_base + c_acc * u
        y1 = q_base + h * h * self.beta * acc1
        yd1 = v_base + h * self.gamma * acc1
        jy, py_ = self._jw(problem, y1, W)
        jyd = self._jw(problem, yd1, W)[0]
        R = lambda x: self._rotate_pairs(problem, x, W * h)     # noqa: E731
        return R(y1), R(yd1 + jy), R(acc1 + 2 * jyd - py_), R(u + 2 * jyd - py_)

    def _corotational_matrix(self, problem, J, h, W, beta_p, c_acc):
        """The exact Newton matrix in ÿ of the turning frame from the W = 0 one, J = [[M + (K_t + γ'D)/β', C_qᵀ],
        [C_q, 0]] at x: ∂x/∂ÿ = R/β', ∂ẋ/∂ÿ = R(hγc + WJ/β'), ∂ẍ/∂ÿ = R(1 + 2WJhγc − W²P/β') on the pairs."""
        nq = problem.nq
        px, py = self._q_pairs(problem)
        I = np.eye(nq)
        W = float(np.real(W))           # a Newton matrix: under complex steps the real part serves
        R = np.column_stack([self._rotate_pairs(problem, e, W * h) for e in I])
        Jm = np.zeros((nq, nq))
        Jm[py, px], Jm[px, py] = 1.0, -1.0
        P = np.zeros((nq, nq))
        P[px, px] = P[py, py] = 1.0
        hgc = h * self.gamma * c_acc
        M, D = problem.mass, problem.damping
        Kt = (J[:nq, :nq] - M) * beta_p - hgc * beta_p * D        # K_t (γ' D / β' = hγc D)
        out = J.astype(np.result_type(J, R), copy=True)
        out[:nq, :nq] = (M @ R @ (I + 2 * W * hgc * Jm - W * W / beta_p * P) + D @ R @ (hgc * I + W / beta_p * Jm)
                         + Kt @ R / beta_p)
        out[nq:, :nq] = J[nq:, :nq] @ R
        return out

    def h_of(self, beta_p):
        """The step size of a β'."""
        return np.sqrt((1 - self.alpha_m) / (self.beta * beta_p * (1 - self.alpha_f)))

    # ---- the projection of SPEC §10 ------------------------------------------------------------------------
    def project_state(self, problem, t1, q, v, a, acc, lam, c_acc):
        """Mass-orthogonal projection of q̇ onto C_q q̇ + c_t = 0, then of (q̈, λ) onto c̈ = 0, with acc rebuilt
        from the projected q̈ (acc = acc_base + c_acc q̈). Each solves [[M, C_qᵀ], [C_q, 0]] [Δx; μ] =
        [0; −(C_q x + g)], so M Δq̈ + C_qᵀ Δλ = 0: the equations of motion keep their residual. Exact (the
        reference path)."""
        Cq = problem.jacobians(t1, q, np.zeros(problem.nc))[1]
        nq, nc = q.size, Cq.shape[0]
        A = np.zeros((nq + nc, nq + nc), dtype=np.result_type(problem.mass, Cq))   # complex under complex steps
        A[:nq, :nq], A[:nq, nq:], A[nq:, :nq] = problem.mass, Cq.T, Cq
        self.stats.projection_factorizations += 1
        lu = la.lu_factor(A, check_finite=False)
        dv = la.lu_solve(lu, np.concatenate([np.zeros(nq), -problem.velocity_constraint_term(t1, q) - Cq @ v]),
                         check_finite=False)[:nq]
        v = v + dv
        rhs = np.concatenate([np.zeros(nq), -problem.acceleration_constraint_term(t1, q, v) - Cq @ a])
        sol = la.lu_solve(lu, rhs, check_finite=False)
        da, dlam = sol[:nq], sol[nq:]
        if not self.alpha_settings.projectMultipliers:
            dlam = 0.0 * dlam
        return v, a + da, acc + c_acc * da, lam + dlam

    def projection_columns(self, problem, t1, q):
        """(Pc, frame angle, split): the constraint columns [:, nq:] of [[M, C_qᵀ], [C_q, 0]]⁻¹, C-contiguous, and
        their dense/sparse split (:func:`fncf_exu.solvers.kernels.split_columns`) for the compiled projection, with
        the inverse's ρ columns for its exact rank-4 correction (:func:`fncf_exu.solvers.kernels.woodbury_columns`).
        Like the iteration matrix: one per active set, the principal submatrix of a full-set template, rotated
        by the kernel where the frame reuse holds."""
        key = (problem.key, "projection-columns")
        cached = self.cache.get(key)
        if cached is not None:
            return cached
        nq = q.size
        A_full, frame = self.projection_template(problem, t1, q)
        S = problem.unknown_index
        self.stats.projection_factorizations += 1
        A = A_full[np.ix_(S, S)]
        inverse = la.inv(A, check_finite=False)
        from fncf_exu.solvers import kernels
        Pc = np.ascontiguousarray(inverse[:, nq:])
        rot_c, rot_s = problem._rot[0], problem._rot[1]
        woodbury = (kernels.woodbury_columns(inverse, A, nq, rot_c, rot_s, problem.kernel_data()) if rot_c >= 0
                    else None)
        cached = (Pc, np.array([frame]), kernels.split_columns(Pc, nq, woodbury=woodbury))
        self.cache.put(key, cached)
        return cached

    def projection_inverse(self, problem, t1, q):
        """[[M, C_qᵀ], [C_q, 0]]⁻¹ at q, cached per active set; the kernel refines with it and rebuilds it
        in place when it has gone stale."""
        key = (problem.key, "projection-inverse")
        cached = self.cache.get(key)
        if cached is None:
            self.stats.projection_factorizations += 1
            cached = np.ascontiguousarray(la.inv(self._projection_matrix(problem, t1, q), check_finite=False))
            self.cache.put(key, cached)
        return cached

    @staticmethod
    def _projection_matrix(problem, t1, q):
        Cq = problem.jacobians(t1, q, np.zeros(problem.nc))[1]
        nq, nc = q.size, Cq.shape[0]
        A = np.zeros((nq + nc, nq + nc))
        A[:nq, :nq], A[:nq, nq:], A[nq:, :nq] = problem.mass, Cq.T, Cq
        return A

    def beta_prime(self, h):
        return (1 - self.alpha_m) / (self.beta * h * h * (1 - self.alpha_f))

    def compiled_matrix(self, problem, h, t1, q, lam, exact=False, W=0.0):
        """(J⁻¹, frame angle, fresh) for the compiled loop: cached per active set; a new set starts
        from the full-set template, ``exact`` rebuilds it at (q, λ). ``W``: the co-rotational rate of the coming
        steps; the matrix then carries the turning frame's terms (:meth:`rate_block`) at W rounded to a grid of
        RATE_TOLERANCE/(hγc) (Newton contraction ≈ 2|ΔW|hγc ≤ RATE_TOLERANCE), rebuilt when that value changes: a
        pure function of W, so a resumed run rebuilds the matrix the uninterrupted one has."""
        key = (problem.key, h, "inverse")
        W = self.matrix_rate(h, W)
        cached = None if exact else self.cache.get(key)
        if cached is not None and (cached[2] if len(cached) > 2 else 0.0) != W:
            cached = None
        if cached is not None:
            self.stats.cache_hits += 1
            return cached[0], cached[1], False
        beta_p = self.beta_prime(h)
        template = None if exact else self._template(problem, h, t1, q, lam, beta_p)
        if template is not None:
            J_full, frame = template
            S = problem.unknown_index
            J = J_full[np.ix_(S, S)]
        else:
            J = self._iteration_matrix(problem, t1, q, lam, beta_p)
            frame = problem.frame_angle(q)
        if W != 0.0:
            J = J.copy()
            J[:problem.nq, :problem.nq] += self.rate_block(problem, h, W)
        # C order: the compiled kernels are specialised (and warmed up) for C-contiguous arrays
        cached = (np.ascontiguousarray(la.inv(J, check_finite=False)), frame)
        self.stats.factorizations += 1
        self.put_inverse(problem, h, cached[0], cached[1], template is not None and W == 0.0, W)
        return cached[0], cached[1], template is None

    def matrix_rate(self, h, W):
        """W on the grid of RATE_TOLERANCE/(hγc): the rate the Newton matrix carries."""
        spacing = self.RATE_TOLERANCE / (h * self.gamma * (1 - self.alpha_f) / (1 - self.alpha_m))
        return float(np.round(W / spacing) * spacing)

    RATE_TOLERANCE = 1e-10      # Newton contraction tolerated from the rounded co-rotational rate in the matrix

    def rate_block(self, problem, h, W):
        """ΔM = M(2WhγcJ − W²P/β') + (W/β') D J: with it the Newton matrix (J₀ + ΔM) diag(R(Wh), 1), which the kernel
        applies by turning the increment's q part back by −Wh, is exact in ÿ of the frame turning at W
        (:meth:`_corotational_matrix`); ΔM commutes with the frame rotation, so the frame reuse holds."""
        nq = problem.nq
        px, py = self._q_pairs(problem)
        Jm = np.zeros((nq, nq))
        Jm[py, px], Jm[px, py] = 1.0, -1.0
        P = np.zeros(nq)
        P[px] = P[py] = 1.0
        beta_p = self.beta_prime(h)
        hgc = h * self.gamma * (1 - self.alpha_f) / (1 - self.alpha_m)
        M, D = problem.mass, problem.damping
        return M @ (2 * W * hgc * Jm - (W * W / beta_p) * np.diag(P)) + (W / beta_p) * (D @ Jm)

    def put_inverse(self, problem, h, Jinv, frame, from_template, W=0.0):
        """Cache an active set's J⁻¹; ``from_template``: it is the inverse of the template's principal submatrix
        (the compiled variable basis updates such inverses from set to set, others it replaces); ``W``: the
        co-rotational rate it was built for (:meth:`rate_block`; then not a template inverse)."""
        key = (problem.key, h, "inverse")
        self.cache.put(key, (Jinv, frame, W))
        exact = self.__dict__.setdefault("_exact_inverses", set())
        if from_template:
            exact.discard(key)
        else:
            exact.add(key)

    def is_template_inverse(self, problem, h):
        return (problem.key, h, "inverse") not in self.__dict__.get("_exact_inverses", ())

    def full_template_inverse(self, problem, h):
        """The full set's template inverse T⁻¹ (the seed rule's all-modes step), once per (system, h)."""
        templates = self.__dict__.setdefault("_templates", {})
        key = (problem.key[:2], h, "full-inverse")
        if key not in templates:
            templates[key] = np.ascontiguousarray(la.inv(templates[(problem.key[:2], h)][0], check_finite=False))
        return templates[key]

    def projection_template(self, problem, t1, q):
        """(A, frame angle): the full set's [[M, C_qᵀ], [C_q, 0]] at q, built once per system."""
        templates = self.__dict__.setdefault("_templates", {})
        tkey = (problem.key[:2], "projection")
        if tkey not in templates:
            full = problem.full_problem()
            x = np.zeros(full.nq + full.nc)
            x[problem.unknown_index[:q.size]] = q
            q_full = x[:full.nq]
            templates[tkey] = (self._projection_matrix(full, t1, q_full), full.frame_angle(q_full))
        return templates[tkey]

    def projection_set_inverse(self, problem, t1, q):
        """(template A, A[S, S]⁻¹, frame angle) of the projection on this active set: the compiled variable basis
        updates A⁻¹ from set to set (and derives the columns of :meth:`projection_columns` from it)."""
        key = (problem.key, "projection-set-inverse")
        cached = self.cache.get(key)
        if cached is None:
            A_full, frame = self.projection_template(problem, t1, q)
            S = problem.unknown_index
            self.stats.projection_factorizations += 1
            cached = (A_full, np.ascontiguousarray(la.inv(A_full[np.ix_(S, S)], check_finite=False)), np.array([frame]))
            self.cache.put(key, cached)
        return cached

    def _template(self, problem, h, t1, q, lam, beta_p):
        """The full-set iteration matrix and its frame angle, built once per (system, h).

        The matrix of any active set is its principal submatrix (the reduced equations are index
        selections of the full ones), so a new active set costs one small inverse, no assembly.
        """
        if not hasattr(problem, "unknown_index"):
            return None
        templates = self.__dict__.setdefault("_templates", {})
        key = (problem.key[:2], h)
        if key not in templates:
            full = problem.full_problem()
            S = problem.unknown_index
            n_full = full.nq + full.nc
            x = np.zeros(n_full)
            x[S] = np.concatenate([q, lam])
            q_full, lam_full = x[:full.nq], x[full.nq:]
            templates[key] = (self._iteration_matrix(full, t1, q_full, lam_full, beta_p), full.frame_angle(q_full))
        return templates[key]

    def _iteration_matrix(self, problem, t1, q, lam, beta_p):
        Kt, Cq = problem.jacobians(t1, q, lam)
        self.stats.jacobian_updates += 1
        nq, nc = q.size, Cq.shape[0]
        J = np.empty((nq + nc, nq + nc), dtype=np.result_type(Kt, Cq))
        J[:nq, :nq] = problem.mass + (Kt + self.gamma / (self.beta * self.h_of(beta_p)) * problem.damping) / beta_p
        J[:nq, nq:] = Cq.T
        J[nq:, :nq] = Cq
        J[nq:, nq:] = 0.0
        return J

    def _step_compiled(self, problem, state, h, step_index, t1, a, lam, q_base, v_base, acc_base, c_acc, beta_p,
                       W=0.0):
        """The Newton loop in one compiled call (fncf_exu.solvers.kernels); Python only refreshes the matrix."""
        from fncf_exu.solvers import kernels
        bt, gm = self.beta, self.gamma
        P = problem.kernel_data()
        F = np.ascontiguousarray(problem.F(t1), dtype=float)
        nt = self.newton
        exact = False
        for _ in range(3):
            q = q_base + h * h * bt * (acc_base + c_acc * a)
            Jinv, frame0, fresh = self.compiled_matrix(problem, h, t1, q, lam, exact,
                                                       W if getattr(problem, "driven_frame", False) else 0.0)
            ints = np.array([problem._rot[0], problem._rot[1], nt.maxIterations, fresh], dtype=np.int64)
            floats = np.array([h, c_acc, bt, beta_p, gm, frame0, nt.relativeTolerance, nt.absoluteTolerance,
                               nt.modifiedNewtonContractivity, gm / (bt * h), 0.1 * nt.constraintTolerance, W])
            status, iterations, norms = kernels.newton_step(a, lam, q_base, v_base, acc_base, F, P, Jinv,
                                                            problem.group, problem._px, problem._py, ints, floats,
                                                            kernels.active_functions(F),
                                                            kernels.work_arrays(a.size, lam.size, P[25].size, P[11].size))
            norms = norms.copy()
            self.stats.newton_iterations += iterations
            self.stats.factorizations += int(norms[3])
            if status == kernels.CONVERGED:
                break
            if status == kernels.NOT_FINITE:
                raise self._diverged("Newton increment is not finite", step_index, t1, [tuple(norms)], problem)
            if fresh:
                raise self._diverged(f"Newton did not converge in {nt.maxIterations} iterations",
                                     step_index, t1, [tuple(norms)], problem)
            exact = True                   # stale matrix: refresh at the current iterate
        self.stats.steps += 1
        if W != 0.0:
            q, v, acc, a = self._corotational_unpack(problem, a, q_base, v_base, acc_base, h, W, c_acc)
        else:
            acc = acc_base + c_acc * a
            q = q_base + h * h * bt * acc
            v = v_base + h * gm * acc
        residual = kernels.constraint_max(q, F, P, lam.size)
        if not residual <= nt.constraintTolerance:
            raise self._diverged(f"converged increments but constraint residual {residual:.3e} > "
                                 f"newton.constraintTolerance={nt.constraintTolerance:g} (the solution is running "
                                 f"away)", step_index, t1, [tuple(norms)], problem)
        if self.alpha_settings.projectVelocityAcceleration and problem.nc:
            v, a, acc, lam = self.project_state(problem, t1, q, v, a, acc, lam, c_acc)
        return State(t1, q, v, a, acc, lam, residual)

    def _increment_error(self, dq, q, group):
        """Position-level increment per group (frame 0, flexible 1) against rtol·|q| + atol; ≤ 1 is converged."""
        rtol, atol = self.newton.relativeTolerance, self.newton.absoluteTolerance
        err = 0.0
        for g in (0, 1):
            sel = group == g
            if sel.any():
                err = max(err, np.max(np.abs(dq[sel])) / (rtol * np.max(np.abs(q[sel])) + atol))
        return err

    def _diverged(self, what, step_index, t, norms, problem):
        active = getattr(problem, "active_modes", None)
        last = norms[-1] if norms else (np.nan, np.nan, np.nan)
        msg = (f"{what} at step {step_index}, t={t:.6g} s: |residual|={last[0]:.3e}, "
               f"|constraints|={last[1]:.3e}, |increment|={last[2]:.3e}"
               + (f", active modes={list(active)}" if active is not None else ""))
        return SolverDivergenceError(msg, step=step_index, time=t, residual_norms=norms,
                                     active_modes=None if active is None else list(active))
