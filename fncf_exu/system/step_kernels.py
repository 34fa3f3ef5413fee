"""Compiled pieces of a co-simulation step (:class:`~fncf_exu.system.stepper.DynamicSolver`,
:class:`~fncf_exu.coupling.fncf_structure.FNCFStructure`): an impulse's velocity jump with the KKT matrix, the
generalized load of :class:`~fncf_exu.items.load_body_external.LoadBodyExternal`, the power factor of a rheonomic
drive row, and the structure's books around a step and a jump, fused so that a DEM step's structure work is the
compiled generalized-α step plus one compiled call per side.

Everything here is the one implementation: the Python methods call these kernels too. All in one module: numba's
on-disk cache does not notice a change in another module that a cached kernel calls.
"""
import numpy as np
from numba import njit

REFINEMENT_SWEEPS = 12          # sweeps of the cached (stale, rotated) KKT inverse before re-inverting
REFINEMENT_TOLERANCE = 1e-13
JUMP_DONE, FIRST_SOLVE_STALE, SECOND_SOLVE_STALE, NOT_FINITE = 0, 1, 2, 3
# FNCFStructure's books (one array, updated in place by the kernels)
DRIVE_WORK, DRIVE_IMPULSE, DAMPING, IMPULSE_WORK, LOAD_WORK, POWER, TORQUE = range(7)
N_BOOKS = 7


@njit(cache=True)
def constraint_jacobian(C, q, F, cq_row, cq_j, cq_k, cq_coef, cl_row, cl_j, cl_coef, cl_fn):
    """C_q (nc, nq) into C: the quadratic rows' two terms and the linear rows' terms, summed in the order of one
    bincount over [quadratic j; quadratic k; linear] (the order of ``ProblemArrays.constraint_jacobian``)."""
    nq = C.shape[1]
    flat = C.reshape(-1)
    flat[:] = 0.0
    for e in range(cq_row.size):
        flat[cq_row[e] * nq + cq_j[e]] += cq_coef[e] * q[cq_k[e]]
    for e in range(cq_row.size):
        flat[cq_row[e] * nq + cq_k[e]] += cq_coef[e] * q[cq_j[e]]
    for e in range(cl_row.size):
        flat[cl_row[e] * nq + cl_j[e]] += cl_coef[e] * F[cl_fn[e]]


@njit(cache=True)
def rotated_into(Y, X, px, py, phi):
    """Y = R X Rᵀ, R the rotation by ``phi`` of the coordinate pairs (px, py) of [q; λ] (rows, then columns)."""
    c, s = np.cos(phi), np.sin(phi)
    Y[:, :] = X
    n = X.shape[0]
    for p in range(px.size):
        i, j = px[p], py[p]
        for col in range(n):
            xa, ya = X[i, col], X[j, col]
            Y[i, col] = c * xa - s * ya
            Y[j, col] = s * xa + c * ya
    for p in range(px.size):
        i, j = px[p], py[p]
        for row in range(n):
            xa, ya = Y[row, i], Y[row, j]
            Y[row, i] = c * xa - s * ya
            Y[row, j] = s * xa + c * ya


@njit(cache=True)
def _frame_inverse(X, px, py, phi):
    """A C-ordered copy of the cached inverse X, rotated into the current frame by ``phi``."""
    Y = np.empty(X.shape)
    if phi != 0.0 and px.size > 0:
        rotated_into(Y, X, px, py, phi)
    else:
        Y[:, :] = X
    return Y


@njit(cache=True)
def _refined_solve(K, R, rhs, fresh):
    """(ok, x): x = R rhs refined against K (R a stale inverse) until |rhs − K x|∞ ≤ tol; ``fresh``: R is K⁻¹, no
    refinement. Not ok when refinement stalls (the caller re-inverts K)."""
    x = np.dot(R, rhs)
    if fresh:
        return True, x
    tol = REFINEMENT_TOLERANCE * max(np.max(np.abs(rhs)), 1e-300)
    for _ in range(REFINEMENT_SWEEPS):
        r = rhs - np.dot(K, x)
        if np.max(np.abs(r)) <= tol:
            return True, x
        x = x + np.dot(R, r)
    return False, x


@njit(cache=True)
def acceleration_term_change(c_acc_out, F1, v_old, v_new, cq_row, cq_j, cq_k, cq_coef, cl_row, cl_j, cl_coef, cl_fn):
    """Δ(q̇ᵀH q̇ + 2 Ċ_q q̇) of a velocity jump (the ∂²c/∂t² and F'' q parts do not change), summed as one bincount
    over [quadratic; linear]."""
    c_acc_out[:] = 0.0
    for e in range(cq_row.size):
        j, k = cq_j[e], cq_k[e]
        c_acc_out[cq_row[e]] += 2.0 * cq_coef[e] * (v_new[j] * v_new[k] - v_old[j] * v_old[k])
    for e in range(cl_row.size):
        j = cl_j[e]
        c_acc_out[cl_row[e]] += cl_coef[e] * (2.0 * F1[cl_fn[e]] * (v_new[j] - v_old[j]))


@njit(cache=True)
def kkt_jump(q, v, a, acc, lam, g, F, F1, mass, damping, cq_row, cq_j, cq_k, cq_coef, cl_row, cl_j, cl_coef, cl_fn,
             px, py, inv1, phi1, fresh1, inv2, phi2, fresh2, reuse2, c_acc, K, mu):
    """The velocity jump of the generalized impulse g (active numbering) at the current state:
    [[M, C_qᵀ], [C_q, 0]] [Δq̇; μ] = [g; 0], then (q̈, λ) consistent again: M Δq̈ + C_qᵀ Δλ = −D Δq̇,
    C_q Δq̈ = −Δ(q̇ᵀHq̇ + 2 Ċ_q q̇), and the auxiliary acceleration follows Δq̈ (× ``c_acc``, as after a step's
    projection). Solve k uses inverse ``invk`` rotated by ``phik`` (``freshk``: it is K⁻¹ itself; ``reuse2``: solve 2
    uses solve 1's matrix). K (the KKT matrix) is written for the caller; inv1 of size 0: none yet.
    Returns (code, work): JUMP_DONE with (q̇, q̈, aux, λ) updated, μ written and the impulse's work g·(q̇⁻ + q̇⁺)/2;
    FIRST/SECOND_SOLVE_STALE (state untouched): that solve needs K re-inverted."""
    nq, nc = q.size, lam.size
    n = nq + nc
    C = np.empty((nc, nq))
    constraint_jacobian(C, q, F, cq_row, cq_j, cq_k, cq_coef, cl_row, cl_j, cl_coef, cl_fn)
    K[:nq, :nq] = mass
    K[:nq, nq:] = C.T
    K[nq:, :nq] = C
    K[nq:, nq:] = 0.0
    if inv1.shape[0] != n:
        return FIRST_SOLVE_STALE, 0.0
    R1 = _frame_inverse(inv1, px, py, phi1)
    rhs = np.zeros(n)
    rhs[:nq] = g
    ok, x = _refined_solve(K, R1, rhs, fresh1)
    if not ok:
        return FIRST_SOLVE_STALE, 0.0
    v_new = v + x[:nq]
    d_term = np.empty(nc)
    acceleration_term_change(d_term, F1, v, v_new, cq_row, cq_j, cq_k, cq_coef, cl_row, cl_j, cl_coef, cl_fn)
    rhs2 = np.empty(n)
    rhs2[:nq] = -np.dot(damping, x[:nq])
    rhs2[nq:] = -d_term
    R2 = R1 if reuse2 else _frame_inverse(inv2, px, py, phi2)
    ok, y = _refined_solve(K, R2, rhs2, fresh2)
    if not ok:
        return SECOND_SOLVE_STALE, 0.0
    work = np.dot(g, 0.5 * (v + v_new))
    v[:] = v_new
    for k in range(nq):
        a[k] += y[k]
        acc[k] += c_acc * y[k]
    for k in range(nc):
        lam[k] += y[nq + k]
    mu[:] = x[nq:]
    return JUMP_DONE, work


@njit(cache=True)
def external_generalized(Q, q, values, t_idx, rho_idx, delta_idx, unit_torque):
    """LoadBodyExternal's Q (zeroed first) of column values (F, τ, f) at q: F on t, τ (unit torque matrix · ρ) on ρ,
    f on δ."""
    Q[:] = 0.0
    for k in range(t_idx.size):
        Q[t_idx[k]] = values[k]
    rho = np.empty(rho_idx.size)
    for k in range(rho_idx.size):
        rho[k] = q[rho_idx[k]]
    torque = np.dot(unit_torque, rho)
    for k in range(rho_idx.size):
        Q[rho_idx[k]] = values[2] * torque[k]
    for k in range(delta_idx.size):
        Q[delta_idx[k]] = values[3 + k]


@njit(cache=True)
def drive_factor(q, F, F1, pj, live, pt, sign, coef, fn):
    """(∂c/∂t, C_q·∂q/∂θ) of a drive row Σ coef F_fn(t) q_j (c = ρ₁ cos θ(t) − ρ₀ sin θ(t)); pj, live: positions
    of the q_j (dead: dropped, value 0); pt, sign: ±q of ∂q_j/∂θ."""
    n = pj.size
    a, qj, b, qt = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    for k in range(n):
        a[k] = coef[k] * F1[fn[k]]
        qj[k] = q[pj[k]] if live[k] else 0.0
        b[k] = coef[k] * F[fn[k]]
        qt[k] = sign[k] * q[pt[k]]
    return np.dot(a, qj), np.dot(b, qt)


@njit(cache=True)
def coo_quadratic(rows, cols, d, v):
    """vᵀDv of a COO matrix."""
    n = rows.size
    x, y = np.empty(n), np.empty(n)
    for k in range(n):
        x[k] = d[k] * v[rows[k]]
        y[k] = v[cols[k]]
    return np.dot(x, y)


@njit(cache=True)
def structure_step_books(books, q0, v0, q1, v1, lam, F, F1, values, h, pj, live, pt, sign, coef, fn, drive_pos,
                         d_rows, d_cols, d_vals, t_idx, rho_idx, delta_idx, unit_torque, Q, Q_prev, received, active,
                         modal_pos, static, q_static, q_out, v_out):
    """FNCFStructure's books over a step (q0, v0) → (q1, v1) of one active set, full numbering: the drive power
    λ c_t and torque at the end (trapezoid with the start's, books[POWER, TORQUE]), damping h v̄ᵀDv̄, and the
    external load's work by the trapezoid of its generalized loads at both ends (Q_prev ← Q), its impulse h Q;
    then the modal state at the end into q_out, v_out (:func:`modal_state`)."""
    rate, lever = drive_factor(q1, F, F1, pj, live, pt, sign, coef, fn)
    lm = lam[drive_pos] if drive_pos >= 0 else 0.0
    p1, tau1 = lm * rate, -lm * lever
    books[DRIVE_WORK] += 0.5 * h * (books[POWER] + p1)
    books[DRIVE_IMPULSE] += 0.5 * h * (books[TORQUE] + tau1)
    books[POWER], books[TORQUE] = p1, tau1
    books[DAMPING] += h * coo_quadratic(d_rows, d_cols, d_vals, 0.5 * (v0 + v1))
    external_generalized(Q, q1, values, t_idx, rho_idx, delta_idx, unit_torque)
    books[LOAD_WORK] += np.dot(0.5 * (Q_prev + Q), q1 - q0)
    Q_prev[:] = Q
    for k in range(Q.size):
        received[k] += h * Q[k]
    modal_state(q1, v1, active, modal_pos, static, q_static, q_out, v_out)


@njit(cache=True)
def structure_jump(books, held, received, modal, low, moment, dt, q, v, a, acc, lam, F, F1, mass, damping, cq_row,
                   cq_j, cq_k, cq_coef, cl_row, cl_j, cl_coef, cl_fn, px, py, inv1, phi1, fresh1, inv2, phi2, fresh2,
                   reuse2, c_acc, K, mu, t_idx, rho_idx, delta_idx, unit_torque, pj, live, pt, sign, coef, fn,
                   drive_pos):
    """FNCFStructure's contact impulse (full numbering = active): ``modal`` (Φᵀ j, all modes) jumps the modes with
    ``low`` (the body's first delta_idx.size) and its ``moment`` about the pin, as LoadBodyExternal's generalized
    impulse (:func:`kkt_jump`); the others' part is held as a force over the next step (``held`` += modal/dt);
    the books take the drive's impulsive work μ c_t, the jump's work and the new drive power. Returns kkt_jump's
    code, NOT_FINITE for a non-finite impulse (not JUMP_DONE: nothing changed)."""
    if not np.isfinite(moment):
        return NOT_FINITE
    for k in range(modal.size):
        if not np.isfinite(modal[k]):
            return NOT_FINITE
    nb = delta_idx.size
    values = np.zeros(3 + nb)
    values[2] = moment
    for k in range(nb):
        values[3 + k] = modal[k] if low[k] else 0.0
    g = np.empty(q.size)
    external_generalized(g, q, values, t_idx, rho_idx, delta_idx, unit_torque)
    rate, lever = drive_factor(q, F, F1, pj, live, pt, sign, coef, fn)
    code, work = kkt_jump(q, v, a, acc, lam, g, F, F1, mass, damping, cq_row, cq_j, cq_k, cq_coef, cl_row, cl_j,
                          cl_coef, cl_fn, px, py, inv1, phi1, fresh1, inv2, phi2, fresh2, reuse2, c_acc, K, mu)
    if code != JUMP_DONE:
        return code
    mu_drive = mu[drive_pos] if drive_pos >= 0 else 0.0
    books[DRIVE_WORK] += mu_drive * rate
    books[DRIVE_IMPULSE] += -mu_drive * lever
    books[IMPULSE_WORK] += work
    for k in range(g.size):
        received[k] += g[k]
    for k in range(held.size):
        held[k] += 0.0 if low[k] else modal[k] / dt
    lm = lam[drive_pos] if drive_pos >= 0 else 0.0       # a jump changes q̇ only: the same drive factor
    books[POWER], books[TORQUE] = lm * rate, -lm * lever
    return code


@njit(cache=True)
def structure_load_row(held, extra, held_moment, static, omega2_static, loaded, q_static, values, item_values, row,
                       columns, q, v, q0, v0):
    """FNCFStructure's load for the coming step from its held modal force f = held (+ ``extra``, size 0: none):
    the unresolved modes' quasi-static q_k = f_k/ω_k² into ``q_static``, LoadBodyExternal's column values
    (0, 0, held moment, f on the loaded body modes) into ``values``, the item's values and the tabulated ``row``
    (size 0: none); q0, v0 ← q, v (the step's start). Returns False, writing nothing, if a value is not finite."""
    m = held.size
    f = np.empty(m)
    for k in range(m):
        f[k] = held[k] + extra[k] if extra.size else held[k]
    values[:] = 0.0
    values[2] = held_moment
    for k in range(loaded.size):
        values[3 + loaded[k]] = f[loaded[k]]
    for k in range(values.size):
        if not np.isfinite(values[k]):
            return False
    for k in range(static.size):
        q_static[k] = f[static[k]] / omega2_static[k]
    item_values[:] = values
    if row.size:
        for k in range(columns.size):
            row[columns[k]] = values[k]
    q0[:] = q
    v0[:] = v
    return True


@njit(cache=True)
def modal_state(q, v, active, delta_pos, static, q_static, q_out, v_out):
    """The body's modal coordinates and velocities over all modes (zeroed first): the active modes' δ, δ̇ and the
    quasi-static modes' q_static (no velocity)."""
    q_out[:] = 0.0
    v_out[:] = 0.0
    for k in range(active.size):
        q_out[active[k]] = q[delta_pos[k]]
        v_out[active[k]] = v[delta_pos[k]]
    for k in range(static.size):          # (over an active mode: the rigid limit's unresolved body mode)
        q_out[static[k]] = q_static[k]
        v_out[static[k]] = 0.0


# ---- the structure's per-step kernels with their fixed arguments held natively ---------------------------------
# Unboxing a kernel's ~40 arguments costs ~3 µs a call; a StructRef holding the fixed ones (one tuple, built once
# per active set) unboxes as one object.
from numba.core import types as _types  # noqa: E402
from numba.core.extending import overload as _overload  # noqa: E402
from numba.experimental import structref as _structref  # noqa: E402


@_structref.register
class HeldType(_types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, _types.unliteral(typ)) for name, typ in fields)


class Held(_structref.StructRefProxy):
    """A kernel's fixed arguments (a tuple; the arrays are shared, not copied)."""


_structref.define_boxing(HeldType, Held)


def _new_held(args):
    raise NotImplementedError


@_overload(_new_held)
def _new_held_impl(args):
    held_type = HeldType(fields=[("args", args)])

    def impl(args):
        st = _structref.new(held_type)
        st.args = args
        return st
    return impl


@njit(cache=True)
def hold(args):
    """The Held of ``args`` (a tuple)."""
    return _new_held(args)


@njit(cache=True)
def structure_step_books_held(books, q0, v0, q1, v1, lam, F, F1, values, q_static, q_out, v_out, fixed):
    """:func:`structure_step_books` with its fixed arguments (h ... static) in ``fixed``."""
    (h, pj, live, pt, sign, coef, fn, drive_pos, d_rows, d_cols, d_vals, t_idx, rho_idx, delta_idx, unit_torque, Q,
     Q_prev, received, active, modal_pos, static) = fixed.args
    structure_step_books(books, q0, v0, q1, v1, lam, F, F1, values, h, pj, live, pt, sign, coef, fn, drive_pos,
                         d_rows, d_cols, d_vals, t_idx, rho_idx, delta_idx, unit_torque, Q, Q_prev, received, active,
                         modal_pos, static, q_static, q_out, v_out)


@njit(cache=True)
def structure_jump_held(books, held, modal, moment, q, v, a, acc, lam, F, F1, inv1, phi1, fresh1, inv2, phi2, fresh2,
                        reuse2, K, mu, fixed):
    """:func:`structure_jump` with its fixed arguments in ``fixed``: (received, low, dt, mass, damping, cq_row, cq_j,
    cq_k, cq_coef, cl_row, cl_j, cl_coef, cl_fn, px, py, c_acc, t_idx, rho_idx, delta_idx, unit_torque, pj, live,
    pt, sign, coef, fn, drive_pos)."""
    (received, low, dt, mass, damping, cq_row, cq_j, cq_k, cq_coef, cl_row, cl_j, cl_coef, cl_fn, px, py, c_acc,
     t_idx, rho_idx, delta_idx, unit_torque, pj, live, pt, sign, coef, fn, drive_pos) = fixed.args
    return structure_jump(books, held, received, modal, low, moment, dt, q, v, a, acc, lam, F, F1, mass, damping,
                          cq_row, cq_j, cq_k, cq_coef, cl_row, cl_j, cl_coef, cl_fn, px, py, inv1, phi1, fresh1, inv2,
                          phi2, fresh2, reuse2, c_acc, K, mu, t_idx, rho_idx, delta_idx, unit_torque, pj, live, pt,
                          sign, coef, fn, drive_pos)
