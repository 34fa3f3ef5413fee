"""Linearised analyses of an assembled system: its undamped eigenfrequencies and its linear static response.

Both work on the summed equations of :class:`~fncf_exu.system.main_system.MainSystem` (every mode active),
M q̈ + K q + C_qᵀ λ = Q(t, q), c(q, t) = 0, linearised about one state (q, λ):

- tangent stiffness K_t = K + H(λ) − ∂Q/∂q, H(λ) = Σ λ_i ∂²c_i/∂q² (``Problem.jacobians``);
- admissible motions: the null space N of C_q (so q = N y moves along the constraints to first order).

``ComputeODE2Eigenvalues`` solves (NᵀK_tN) y = ω² (NᵀMN) y (Exudyn's name and meaning; FNCF's mass matrix is
singular, but NᵀMN is regular because [[M, C_qᵀ], [C_q, 0]] is). ``SolveStaticLinear`` solves the
linearised static equations once. A state that is not an equilibrium makes the linearisation of little
meaning: both report the static imbalance, and the multipliers default to those that balance the static
forces best (exactly, at an equilibrium).
"""
from types import SimpleNamespace

import numpy as np
import scipy.linalg as la

from fncf_exu.errors import SettingsError


def _state(mbs, coordinates, multipliers, time):
    """(problem, t, q, λ, info) at the given or the initial state."""
    problem = mbs.problem(None)
    t = 0.0 if time is None else float(time)
    if not np.isfinite(t):
        raise SettingsError(f"time must be finite, got {time!r}")
    if coordinates is None:
        q = problem.initial_coordinates(t)[0]
    else:
        q = np.asarray(coordinates, dtype=float).ravel()
        if q.shape != (problem.nq,) or not np.all(np.isfinite(q)):
            raise SettingsError(f"coordinates must be {problem.nq} finite values (the system's q), got shape "
                                f"{np.shape(coordinates)}")
    Kt, C = problem.jacobians(t, q, np.zeros(problem.nc))
    # with λ = 0 the multiplier-free part of the static force; the H(λ) term is added below
    force = problem.arrays.loads(problem.F(t), q) - problem.stiffness @ q
    if multipliers is None:
        lam = la.lstsq(C.T, force)[0] if problem.nc else np.zeros(0)
    else:
        lam = np.asarray(multipliers, dtype=float).ravel()
        if lam.shape != (problem.nc,) or not np.all(np.isfinite(lam)):
            raise SettingsError(f"multipliers must be {problem.nc} finite values (the system's λ), got shape "
                                f"{np.shape(multipliers)}")
    imbalance = force - C.T @ lam
    scale = max(float(np.linalg.norm(force)), float(np.linalg.norm(C.T @ lam)), 1e-300)
    info = {"static_imbalance": float(np.linalg.norm(imbalance)),
            "static_imbalance_relative": float(np.linalg.norm(imbalance)) / scale,
            "constraint_residual": float(np.max(np.abs(problem.constraints(t, q)))) if problem.nc else 0.0}
    return problem, t, q, lam, info


def constraint_null_space(C, singularValuesTolerance=1e-12):
    """Orthonormal basis N (nq, nq − rank) of the null space of C (rank from the singular values above
    ``singularValuesTolerance`` times the largest)."""
    if C.shape[0] == 0:
        return np.eye(C.shape[1])
    return la.null_space(C, rcond=singularValuesTolerance)


def ComputeODE2Eigenvalues(mbs, numberOfEigenvalues=0, convert2Frequencies=False, useAbsoluteValues=True,
                           singularValuesTolerance=1e-12, coordinates=None, multipliers=None, time=None,
                           returnInfo=False):
    """Undamped eigenvalues of ``mbs`` linearised about a state, constraints included (Exudyn's
    ``ComputeODE2Eigenvalues``): returns ``[eigenValues, eigenVectors]``.

    - eigenValues: ω² [rad²/s²] ascending (or, with ``convert2Frequencies``, √|ω²| / 2π in Hz);
      ``useAbsoluteValues`` takes |ω²| (round-off makes zero eigenvalues of free motions slightly negative).
    - eigenVectors: (nq, k) mode shapes in the system coordinates q (``mbs.problem(None)``), mass-normalised
      (Vᵀ M V = I).
    - The state: ``coordinates`` q (default the initial state), ``multipliers`` λ (default: the
      least-squares solution of C_qᵀ λ = Q − K q, exact at an equilibrium: a hanging pendulum needs it),
      ``time`` t of the loads (default 0).
    - ``numberOfEigenvalues``: the lowest k (0: all, nq − rank C_q).
    - ``returnInfo``: also return a dict with the static imbalance at the state, the constraint residual,
      the number of degrees of freedom and whether the tangent stiffness was symmetric.

    Damping is ignored. A non-symmetric tangent stiffness (follower loads under a preload) gives a
    general eigenproblem; complex values are returned as such if their imaginary part is not round-off.
    """
    problem, t, q, lam, info = _state(mbs, coordinates, multipliers, time)
    Kt, C = problem.jacobians(t, q, lam)
    N = constraint_null_space(C, singularValuesTolerance)
    if N.shape[1] == 0:
        raise SettingsError("the system has no degree of freedom: C_q has full column rank at this state")
    Mr = N.T @ problem.mass @ N
    Mr = 0.5 * (Mr + Mr.T)
    Kr = N.T @ Kt @ N
    mass_eigs = np.linalg.eigvalsh(Mr)
    if mass_eigs[0] <= 1e-12 * mass_eigs[-1]:
        raise SettingsError(f"the mass matrix is singular on the constraints' null space (smallest eigenvalue "
                            f"{mass_eigs[0]:.3g} of {mass_eigs[-1]:.3g}): a free coordinate without mass")
    asym = float(np.abs(Kr - Kr.T).max()) if Kr.size else 0.0
    symmetric = asym <= 1e-10 * max(float(np.abs(Kr).max()), 1e-300)
    if symmetric:
        values, Y = la.eigh(0.5 * (Kr + Kr.T), Mr)
    else:
        values, Y = la.eig(Kr, Mr)
        order = np.argsort(values.real, kind="stable")
        values, Y = values[order], Y[:, order]
        if np.all(np.abs(values.imag) <= 1e-10 * max(float(np.abs(values).max()), 1e-300)):
            values, Y = values.real, Y.real
        Y = Y / np.sqrt(np.einsum("ik,ij,jk->k", Y.conj(), Mr, Y)).real
    V = N @ Y
    if useAbsoluteValues:
        values = np.abs(values)
        order = np.argsort(values, kind="stable")
        values, V = values[order], V[:, order]
    k = values.size if not numberOfEigenvalues else int(numberOfEigenvalues)
    if not 1 <= k <= values.size:
        raise SettingsError(f"numberOfEigenvalues must lie in [0, {values.size}] (the system's degrees of freedom), "
                            f"got {numberOfEigenvalues!r}")
    values, V = values[:k], V[:, :k]
    if convert2Frequencies:
        values = np.sqrt(np.abs(values)) / (2.0 * np.pi)
    info.update(degrees_of_freedom=int(N.shape[1]), symmetric_stiffness=bool(symmetric),
                stiffness_asymmetry=asym, time=t)
    return [values, V, info] if returnInfo else [values, V]


def SolveStaticLinear(mbs, time=None, coordinates=None, multipliers=None, refinementIterations=0,
                      singularValuesTolerance=1e-12):
    """The linear static response of ``mbs`` about a state (default the initial one): one solve of

        [[K_t, C_qᵀ], [C_q, 0]] [Δq; λ] = [Q(t, q) − K q; −c(q)],

    the static equations K q + C_qᵀλ = Q, c = 0 linearised about (q, λ₀) with the total multipliers λ as
    unknowns; K_t = K + H(λ₀) − ∂Q/∂q at the multipliers λ₀ of the state (default: those balancing its
    static forces best; zero at an unloaded state). That is a linear FE static solve for a structure held by
    its constraints. ``refinementIterations`` > 0 then takes that many Newton steps on the full (nonlinear)
    equations from there (stopping early at round-off), which shows what the linearisation neglected.

    Returns a namespace: ``q`` (nq,), ``lam`` (nc,), ``displacement`` q − q_state, and ``info`` with the
    residuals of the full static equations at the result (``static_residual``: max |K q + C_qᵀλ − Q|,
    ``static_residual_relative`` to max |Q|, ``constraint_residual``: max |c|) and the iterations taken.
    A system without a static equilibrium (a free body, a mechanism) has a singular matrix: a SettingsError
    names its rank.
    """
    if int(refinementIterations) != refinementIterations or refinementIterations < 0:
        raise SettingsError(f"refinementIterations must be an integer >= 0, got {refinementIterations!r}")
    problem, t, q0, lam0, info0 = _state(mbs, coordinates, multipliers, time)
    nq, nc = problem.nq, problem.nc
    F = problem.F(t)
    A = problem.arrays

    def matrix(q, lam):
        Kt, C = problem.jacobians(t, q, lam)
        S = np.zeros((nq + nc, nq + nc))
        S[:nq, :nq], S[:nq, nq:], S[nq:, :nq] = Kt, C.T, C
        return S

    def residual(q, lam):
        return problem.stiffness @ q + A.constraint_jacobian_T_times(F, q, lam) - A.loads(F, q)

    S = matrix(q0, lam0)
    sv = np.linalg.svd(S, compute_uv=False)
    rank = int(np.sum(sv > singularValuesTolerance * sv[0]))
    if rank < nq + nc:
        raise SettingsError(f"the linearised static equations are singular (rank {rank} of {nq + nc}): the system "
                            f"has free motions without stiffness (a free body or a mechanism) at this state")
    x = np.linalg.solve(S, np.concatenate([A.loads(F, q0) - problem.stiffness @ q0, -problem.constraints(t, q0)]))
    q, lam = q0 + x[:nq], x[nq:]
    scale = max(float(np.max(np.abs(A.loads(F, q)))) if nq else 0.0, 1e-300)
    iterations = 0
    for _ in range(int(refinementIterations)):
        r = np.concatenate([residual(q, lam), problem.constraints(t, q)])
        if np.max(np.abs(r)) <= 1e-13 * scale:
            break
        dx = np.linalg.solve(matrix(q, lam), -r)
        q, lam = q + dx[:nq], lam + dx[nq:]
        iterations += 1
    r = residual(q, lam)
    info = {"static_residual": float(np.max(np.abs(r))), "static_residual_relative": float(np.max(np.abs(r))) / scale,
            "constraint_residual": float(np.max(np.abs(problem.constraints(t, q)))) if nc else 0.0,
            "initial_static_imbalance": info0["static_imbalance"], "condition_number": float(sv[0] / sv[-1]),
            "refinement_iterations": iterations, "time": t}
    return SimpleNamespace(q=q, lam=lam, displacement=q - q0, info=info, problem=problem)
