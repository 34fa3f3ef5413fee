"""Compiled generalized-α steps for any assembled system (numba).

The items write their equations once, as terms (:mod:`fncf_exu.system.assembly`); these kernels evaluate
the terms: M a + D v + K q + C_qᵀ λ − Q(t, q) and c(q, t), with Q and c at most linear/quadratic in q. A
Python-level Newton iteration costs 15–30 µs in call overhead whatever the mode count (SPEC §5), which
would hide what a smaller basis saves, hence one compiled call per stretch of steps.

The problem's arrays travel as one tuple ``P`` (see :meth:`fncf_exu.system.main_system.Problem.kernel_data`).
Status codes: CONVERGED; REFRESH (a stale iteration matrix contracts too slowly: refresh it at the returned
iterate); NOT_CONVERGED; NOT_FINITE; CONSTRAINTS_VIOLATED; TOO_LARGE; and from :func:`integrate` DONE / SELECT.
"""
import numpy as np
from numba import njit
from numba.typed import List as _List
from numba.core import cgutils as _cgutils
from numba.core import types as _types
from numba.extending import intrinsic as _intrinsic

CONVERGED, REFRESH, NOT_CONVERGED, NOT_FINITE, CONSTRAINTS_VIOLATED, TOO_LARGE = 0, 1, 2, 3, 4, 5
DONE, SELECT = 10, 11
REBUILD = 12             # internal to newton_step: rebuild the stale matrix at the iterate, then go on
# without frame reuse a stale matrix is refreshed (Schur complement, :func:`schur_inverse`) once the iterations
# it has cost beyond a fresh one's since its last refresh add up to a refresh's price (rent or buy: at most twice
# the best schedule's cost), or at once when it contracts worse than this. Measured on slider-crank-flexible: a
# refresh 31 µs, an iteration 2.5 µs. A fixed contraction threshold cannot serve both multibody scenarios:
# 0.03 is best for pendulum-flexible and 0.3 for slider-crank-flexible.
STALE_REFRESH_CONTRACTION = 0.5
REFRESH_COST_ITERATIONS = 12.0
# a stale matrix without frame reuse converges linearly: stop only when the estimated remaining error, contraction
# × last increment, is this fraction of the tolerance (the velocity gets γ/(βh) times it; a free rigid spin with
# the projection: phase error 1.4e-6 → 4.1e-7; +5.5 % / +12 % Newton iterations on pendulum / slider-crank-flexible)
STALE_REMAINING = 1e-3
# where M has no well-conditioned regular block (the 3d form's near-massless coordinates) the projection refines
# with a stale full inverse instead, rebuilt once a sweep contracts less than this
PROJECTION_REBUILD_CONTRACTION = 0.5
# a per-step helper that allocates nothing and returns no array is compiled without reference counting: numba
# increfs and decrefs every array argument of a callee that branches (P alone holds 28): ~0.4 µs a call, most of the
# projection's cost on a small active set
leaf = njit(cache=True, _nrt=False)
# numba fixes up a negative value of every signed index; the projection's per-step helpers cast their gathered
# indices to unsigned (the same bits, measured: the acceleration rows 0.60 → 0.30 µs on rotor-cyclic)
_u = np.uint64


@leaf
def _linear_loads(F, active_fns, P, lin):
    """lin[u] = Σ_f F_f coef over the terms of entry u (P[27]) of the loads linear in q."""
    ql_coef, ql_ptr, term_entry = P[20], P[21], P[27]
    lin[:] = 0.0
    for f in active_fns:
        value = F[f]
        for t in range(ql_ptr[f], ql_ptr[f + 1]):
            lin[term_entry[t]] += ql_coef[t] * value


@njit(cache=True)
def constraint_max(q, F, P, nc):
    """max |c(q)|."""
    return _constraint_max(q, F, P, np.empty(nc))


@leaf
def _constraint_max(q, F, P, c):
    """max |c(q)|; ``c``: work array (nc)."""
    nc = c.size
    cq_row, cq_j, cq_k, cq_coef = P[7], P[8], P[9], P[10]
    cl_row, cl_j, cl_coef, cl_fn = P[11], P[12], P[13], P[14]
    cc_row, cc_coef, cc_fn = P[15], P[16], P[17]
    c[:] = 0.0
    for t in range(cq_row.size):
        c[cq_row[t]] += cq_coef[t] * q[cq_j[t]] * q[cq_k[t]]
    for t in range(cl_row.size):
        c[cl_row[t]] += cl_coef[t] * F[cl_fn[t]] * q[cl_j[t]]
    for t in range(cc_row.size):
        c[cc_row[t]] += cc_coef[t] * F[cc_fn[t]]
    out = 0.0
    for i in range(nc):
        out = max(out, abs(c[i]))
    return out


@njit(cache=True)
def iteration_matrix(q, lam, F, active_fns, P, beta_p, gamma_p, J):
    """J = [[M + (K + H(λ) − ∂Q/∂q + γ' D)/β', C_qᵀ], [C_q, 0]] at (q, λ), in place."""
    (M, k_r, k_c, k_v, d_r, d_c, d_v, cq_row, cq_j, cq_k, cq_coef, cl_row, cl_j, cl_coef, cl_fn,
     cc_row, cc_coef, cc_fn, ql_row, ql_j, ql_coef, ql_ptr, qc_row, qc_coef, qc_ptr) = P[:25]
    nq = q.size
    J[:, :] = 0.0
    J[:nq, :nq] = M
    for t in range(k_r.size):
        J[k_r[t], k_c[t]] += k_v[t] / beta_p
    for t in range(d_r.size):
        J[d_r[t], d_c[t]] += gamma_p * d_v[t] / beta_p
    for f in active_fns:
        for t in range(ql_ptr[f], ql_ptr[f + 1]):
            J[ql_row[t], ql_j[t]] -= ql_coef[t] * F[f] / beta_p
    for t in range(cq_row.size):
        r, j, k, cf = nq + cq_row[t], cq_j[t], cq_k[t], cq_coef[t]
        J[r, j] += cf * q[k]
        J[r, k] += cf * q[j]
        J[j, r] += cf * q[k]
        J[k, r] += cf * q[j]
        w = cf * lam[cq_row[t]] / beta_p
        J[j, k] += w
        J[k, j] += w
    for t in range(cl_row.size):
        r, j = nq + cl_row[t], cl_j[t]
        cf = cl_coef[t] * F[cl_fn[t]]
        J[r, j] += cf
        J[j, r] += cf


@leaf
def _velocity_rows(q, v, F, F1, P, out):
    """out = C_q(q) v + ∂c/∂t: the velocity-level constraints."""
    cq_row, cq_j, cq_k, cq_coef = P[7], P[8], P[9], P[10]
    cl_row, cl_j, cl_coef, cl_fn = P[11], P[12], P[13], P[14]
    cc_row, cc_coef, cc_fn = P[15], P[16], P[17]
    out[:] = 0.0
    for t in range(cq_row.size):
        j, k = _u(cq_j[t]), _u(cq_k[t])
        out[_u(cq_row[t])] += cq_coef[t] * (q[j] * v[k] + q[k] * v[j])
    for t in range(cl_row.size):
        j, f = _u(cl_j[t]), _u(cl_fn[t])
        out[_u(cl_row[t])] += cl_coef[t] * (F[f] * v[j] + F1[f] * q[j])
    for t in range(cc_row.size):
        out[_u(cc_row[t])] += cc_coef[t] * F1[_u(cc_fn[t])]


@leaf
def _acceleration_rows(q, v, a, F, F1, F2, P, out):
    """out = c̈ = C_q q̈ + q̇ᵀH q̇ + 2 ∂C_q/∂t q̇ + ∂²c/∂t²: the acceleration-level constraints."""
    cq_row, cq_j, cq_k, cq_coef = P[7], P[8], P[9], P[10]
    cl_row, cl_j, cl_coef, cl_fn = P[11], P[12], P[13], P[14]
    cc_row, cc_coef, cc_fn = P[15], P[16], P[17]
    out[:] = 0.0
    for t in range(cq_row.size):
        j, k = _u(cq_j[t]), _u(cq_k[t])
        out[_u(cq_row[t])] += cq_coef[t] * (q[j] * a[k] + q[k] * a[j] + 2.0 * v[j] * v[k])
    for t in range(cl_row.size):
        j, f = _u(cl_j[t]), _u(cl_fn[t])
        out[_u(cl_row[t])] += cl_coef[t] * (F[f] * a[j] + 2.0 * F1[f] * v[j] + F2[f] * q[j])
    for t in range(cc_row.size):
        out[_u(cc_row[t])] += cc_coef[t] * F2[_u(cc_fn[t])]


@leaf
def _level_rows(g_of, q, v, x, F, F1, F2, P, g):
    """g = the velocity (g_of 0, x = q̇) or acceleration (g_of 1, x = q̈) constraints; returns (|g|∞, |x|∞)."""
    if g_of == 0:
        _velocity_rows(q, x, F, F1, P, g)
    else:
        _acceleration_rows(q, v, x, F, F1, F2, P, g)
    gmax = 0.0
    for i in range(g.size):
        gmax = max(gmax, abs(g[i]))
    xmax = 0.0
    for i in range(x.size):
        xmax = max(xmax, abs(x[i]))
    return gmax, xmax


@njit(cache=True)
def projection_matrix(q, F, P, A):
    """A = [[M, C_qᵀ], [C_q, 0]] at q, in place."""
    M = P[0]
    nq = q.size
    A[:, :] = 0.0
    A[:nq, :nq] = M
    cq_row, cq_j, cq_k, cq_coef = P[7], P[8], P[9], P[10]
    cl_row, cl_j, cl_coef, cl_fn = P[11], P[12], P[13], P[14]
    for t in range(cq_row.size):
        r, j, k, cf = nq + cq_row[t], cq_j[t], cq_k[t], cq_coef[t]
        A[r, j] += cf * q[k]
        A[r, k] += cf * q[j]
        A[j, r] += cf * q[k]
        A[k, r] += cf * q[j]
    for t in range(cl_row.size):
        r, j = nq + cl_row[t], cl_j[t]
        cf = cl_coef[t] * F[cl_fn[t]]
        A[r, j] += cf
        A[j, r] += cf


def split_columns(Pc, nq, dense_fraction=0.25, woodbury=None):
    """``Pc`` as (Dᵀ, D rows, D columns, D rows < nq, sparse rows, columns, values, sparse rows < nq): the
    columns that are dense in more than ``dense_fraction`` of the rows, on the rows dense in more than that
    fraction of them, as one dense block; the other entries as a row-sorted list (q rows first). At the
    template's frame (ρ = (1, 0)) half of the bilinear constraints' columns hold only round-off (≤ 1e-16
    max|Pc|, dropped): the split does a third of the dense work."""
    Pc = np.asarray(Pc, dtype=float)
    nz = np.abs(Pc) > 1e-15 * (np.abs(Pc).max() if Pc.size else 0.0)
    cols = np.flatnonzero(nz.sum(axis=0) > dense_fraction * Pc.shape[0])
    rows = np.flatnonzero(nz[:, cols].sum(axis=1) > dense_fraction * cols.size)   # ascending: q rows first
    rest = nz.copy()
    rest[np.ix_(rows, cols)] = False
    s_row, s_col = np.nonzero(rest)                           # row-major: q rows first
    if woodbury is None:                # no ρ-column correction: the kernel sweeps
        woodbury = (np.zeros((0, Pc.shape[0])), np.zeros((0, Pc.shape[1])), np.zeros(0),
                    np.zeros((0, 4), dtype=np.int64), np.zeros((0, 3), dtype=np.int64))
    return (np.ascontiguousarray(Pc[np.ix_(rows, cols)].T), rows.astype(np.int64), cols.astype(np.int64),
            int(np.sum(rows < nq)), s_row.astype(np.int64), s_col.astype(np.int64),
            np.ascontiguousarray(Pc[s_row, s_col]), int(np.sum(s_row < nq))) + tuple(woodbury)


def woodbury_columns(inverse, A, nq, rot_c, rot_s, P):
    """(A⁻¹[:, ρ]ᵀ, C_q[:, ρ]ᵀ of the template, memo, the constraint terms in ρ (:func:`rho_terms`)) for the
    rank-4 correction of :func:`_project_level`: rotated back to the template's frame, C_q differs from the
    template's only in its two ρ columns. memo: the velocity level's weights, reused by the acceleration level of
    the same step (:func:`_woodbury_weights`)."""
    nc = A.shape[0] - nq
    return (np.ascontiguousarray(inverse[:, [rot_c, rot_s]].T), np.ascontiguousarray(A[nq:, [rot_c, rot_s]].T),
            np.full(4 * nc + 16, np.nan)) + rho_terms(P, rot_c, rot_s)


@njit(cache=True)
def rho_terms(P, rot_c, rot_s):
    """The entries of C_q[:, ρ] by term, in term order: (term, row, partner, ρ column 0/1) of the bilinear terms
    (the entry is coef × q[partner]; a term in both ρ coordinates gives two) and (term, row, ρ column) of the
    linear ones (coef × F[fn])."""
    cq_row, cq_j, cq_k = P[7], P[8], P[9]
    cl_row, cl_j = P[11], P[12]
    rq = np.empty((2 * cq_row.size, 4), dtype=np.int64)
    n = 0
    for t in range(cq_row.size):
        for own, partner in ((cq_j[t], cq_k[t]), (cq_k[t], cq_j[t])):
            if own == rot_c or own == rot_s:
                rq[n, 0], rq[n, 1], rq[n, 2], rq[n, 3] = t, cq_row[t], partner, 0 if own == rot_c else 1
                n += 1
    rl = np.empty((cl_row.size, 3), dtype=np.int64)
    m = 0
    for t in range(cl_row.size):
        if cl_j[t] == rot_c or cl_j[t] == rot_s:
            rl[m, 0], rl[m, 1], rl[m, 2] = t, cl_row[t], 0 if cl_j[t] == rot_c else 1
            m += 1
    return np.ascontiguousarray(rq[:n]), np.ascontiguousarray(rl[:m])


@njit(cache=True)
def projection_constants(P, nq, enabled):
    """(state, M_RR⁻¹, R, Z) for :func:`projection_factor` and :func:`projection_inverse`: Z the coordinates without mass (rows and columns
    of M zero: FNCF δ), R the rest; state[0] = 1 if M_RR is regular, else −1 (full inverses)."""
    M = P[0]
    state = -np.ones(1)
    if not enabled:
        return state, np.empty((0, 0)), np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64)
    massless = np.zeros(nq, dtype=np.bool_)
    for i in range(nq):
        massless[i] = np.all(M[i] == 0.0) and np.all(M[:, i] == 0.0)
    Z = np.where(massless)[0]
    R = np.where(~massless)[0]
    M_RR = np.empty((R.size, R.size))
    for a in range(R.size):
        for b in range(R.size):
            M_RR[a, b] = M[R[a], R[b]]
    if R.size == 0 or not np.all(np.isfinite(M_RR)) or np.linalg.matrix_rank(M_RR) < R.size:
        return state, np.empty((0, 0)), R, Z
    Minv = np.ascontiguousarray(np.linalg.inv(M_RR))
    err = np.abs(M_RR @ Minv - np.eye(R.size)).max()
    if np.isfinite(err) and err <= 1e-8:
        state[0] = 1.0
    return state, Minv, R, Z


@njit(cache=True)
def projection_inverse(q, F, P, pconst, Ainv, A_work):
    """Ainv = [[M, C_qᵀ], [C_q, 0]]⁻¹ at q, in place: with M_RR⁻¹ constant, only the Schur complement
    [[0, C_Zᵀ], [C_Z, −C_R M_RR⁻¹ C_Rᵀ]] ((nz + nc)², z the massless coordinates) is inverted; a full inverse
    where M has no such structure."""
    state, Minv, R, Z = pconst
    if state[0] <= 0.0:
        projection_matrix(q, F, P, A_work)
        Ainv[:, :] = np.linalg.inv(A_work)
        return
    cq_row, cq_j, cq_k, cq_coef = P[7], P[8], P[9], P[10]
    cl_row, cl_j, cl_coef, cl_fn = P[11], P[12], P[13], P[14]
    nq = q.size
    nc = Ainv.shape[0] - nq
    nr, nz = R.size, Z.size
    m = nz + nc
    C = np.zeros((nc, nq))
    for t in range(cq_row.size):
        C[cq_row[t], cq_j[t]] += cq_coef[t] * q[cq_k[t]]
        C[cq_row[t], cq_k[t]] += cq_coef[t] * q[cq_j[t]]
    for t in range(cl_row.size):
        C[cl_row[t], cl_j[t]] += cl_coef[t] * F[cl_fn[t]]
    C_R = np.empty((nc, nr))
    for a in range(nr):
        C_R[:, a] = C[:, R[a]]
    W = Minv @ np.ascontiguousarray(C_R.T)   # M_RR⁻¹ C_Rᵀ
    S = np.zeros((m, m))
    for a in range(nz):
        for r in range(nc):
            S[a, nz + r] = C[r, Z[a]]
            S[nz + r, a] = C[r, Z[a]]
    S[nz:, nz:] = -(C_R @ W)
    Sinv = np.linalg.inv(S)
    WS = W @ np.ascontiguousarray(Sinv[nz:, :])   # M⁻¹Bᵀ S⁻¹, Bᵀ = [0 | C_Rᵀ]
    top = Minv + np.ascontiguousarray(WS[:, nz:]) @ np.ascontiguousarray(W.T)
    pos = np.empty(m, dtype=np.int64)     # the (Z, constraint) unknowns in Ainv
    for a in range(nz):
        pos[a] = Z[a]
    for r in range(nc):
        pos[nz + r] = nq + r
    _scatter_blocks(Ainv, R, pos, top, WS, np.ascontiguousarray(WS.T), Sinv)


@njit(cache=True)
def _scatter_blocks(out, pk, pb, top, upper, lower, Sinv):
    """A block inverse from its Schur complement, written to its places: out[pk, pk] = top,
    out[pk, pb] = −upper, out[pb, pk] = −lower, out[pb, pb] = Sinv."""
    for a in range(pk.size):
        for b in range(pk.size):
            out[pk[a], pk[b]] = top[a, b]
        for b in range(pb.size):
            out[pk[a], pb[b]] = -upper[a, b]
            out[pb[b], pk[a]] = -lower[b, a]
    for a in range(pb.size):
        for b in range(pb.size):
            out[pb[a], pb[b]] = Sinv[a, b]


@leaf
def _apply_columns(split, g, d, gd, q_only):
    """d = Pc g (rows < nq only if ``q_only``) with the split of :func:`split_columns`; ``gd``: work."""
    Dt, d_rows, d_cols, n_dq, s_row, s_col, s_val, n_sq = split[:8]
    nd = n_dq if q_only else d_rows.size
    ns = n_sq if q_only else s_row.size
    d[:] = 0.0
    y = gd[:nd]
    y[:] = 0.0
    ncd = d_cols.size
    j = 0
    while j + 4 <= ncd:                    # four contiguous rows of Dᵀ per pass over y: vectorised, y loaded once
        g0, g1, g2, g3 = g[_u(d_cols[j])], g[_u(d_cols[j + 1])], g[_u(d_cols[j + 2])], g[_u(d_cols[j + 3])]
        r0, r1, r2, r3 = Dt[j], Dt[j + 1], Dt[j + 2], Dt[j + 3]
        for i in range(nd):
            y[i] += (r0[i] * g0 + r1[i] * g1) + (r2[i] * g2 + r3[i] * g3)
        j += 4
    while j < ncd:
        gj = g[_u(d_cols[j])]
        row = Dt[j]
        for i in range(nd):
            y[i] += row[i] * gj
        j += 1
    for i in range(nd):
        d[_u(d_rows[i])] = y[i]
    for t in range(ns):
        d[_u(s_row[t])] += s_val[t] * g[_u(s_col[t])]


@leaf
def _lam_block(split, g, out, gd, nq):
    """out[k] = Pc[nq:] g[k], k = 0, 1 (the multiplier rows) with the split of :func:`split_columns`, in one
    pass; ``gd``: work."""
    Dt, d_rows, d_cols, n_dq, s_row, s_col, s_val, n_sq = split[:8]
    nd = d_rows.size - n_dq
    y0 = gd[:nd]
    y1 = gd[nd:2 * nd]
    y0[:] = 0.0
    y1[:] = 0.0
    ncd = d_cols.size
    j = 0
    while j + 2 <= ncd:                    # two rows of Dᵀ per pass, as in _apply_columns
        ca, cb = _u(d_cols[j]), _u(d_cols[j + 1])
        a0, a1, b0, b1 = g[0, ca], g[1, ca], g[0, cb], g[1, cb]
        r0, r1 = Dt[j, n_dq:], Dt[j + 1, n_dq:]
        for i in range(nd):
            y0[i] += r0[i] * a0 + r1[i] * b0
            y1[i] += r0[i] * a1 + r1[i] * b1
        j += 2
    while j < ncd:
        g0, g1 = g[0, _u(d_cols[j])], g[1, _u(d_cols[j])]
        row = Dt[j, n_dq:]
        for i in range(nd):
            y0[i] += row[i] * g0
            y1[i] += row[i] * g1
        j += 1
    out[:, :] = 0.0
    for i in range(nd):
        r = _u(d_rows[n_dq + i] - nq)
        out[0, r] = y0[i]
        out[1, r] = y1[i]
    for t in range(n_sq, s_row.size):
        r, k = _u(s_row[t] - nq), _u(s_col[t])
        out[0, r] += s_val[t] * g[0, k]
        out[1, r] += s_val[t] * g[1, k]


@leaf
def _invert_small(K, W):
    """K⁻¹ in place (Gauss-Jordan, partial pivoting): a 4×4 without a LAPACK call; W: work (n, 2n)."""
    n = K.shape[0]
    for i in range(n):
        for k in range(n):
            W[i, k] = K[i, k]
            W[i, n + k] = 1.0 if k == i else 0.0
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(W[r, c]) > abs(W[p, c]):
                p = r
        if p != c:
            for k in range(2 * n):
                W[c, k], W[p, k] = W[p, k], W[c, k]
        piv = W[c, c]
        for k in range(2 * n):
            W[c, k] /= piv
        for r in range(n):
            if r != c and W[r, c] != 0.0:
                f = W[r, c]
                for k in range(2 * n):
                    W[r, k] -= f * W[c, k]
    for i in range(n):
        for k in range(n):
            K[i, k] = W[i, n + k]


@leaf
def _woodbury_weights(q, F, P, split, phi, c, s, rot_c, rot_s, cpx, cpy, g, gd, wk, reuse):
    """The rank-4 correction of the template's inverse, in the template's frame: with ΔA = U Vᵀ,
    U = [e_ρ, w], V = [w, e_ρ], w = [0; ΔC_ρ] (ΔC_ρ: the ρ columns of R_cᵀ C_q(q) R_q − C_q(template)),
    A⁻¹ b = A_t⁻¹ b − A_t⁻¹ U y, y = (I + Vᵀ A_t⁻¹ U)⁻¹ Vᵀ A_t⁻¹ b, b = [0; −g]: g becomes g + ΔC_ρ y_w
    in place and A_t⁻¹[:, ρ] y_ρ (returned y[:2]) adds to the applied columns. The 4×4 system depends on
    (q, F) only: kept in the split's memo, and with ``reuse`` (the acceleration level after the velocity level
    of the same step, same q and F) taken from it, not rebuilt. ``wk``: work (4 + 2 nc + 32): y (4) on return,
    then C and the 4×4 inversion's."""
    col, ct, memo = split[8], split[9], split[10]
    nq = q.size
    nc = g.size
    cq_coef, cl_coef, cl_fn = P[10], P[13], P[14]
    dC = memo[:2 * nc].reshape((2, nc))       # memo = [ΔC_ρ | Pc[nq:] ΔC_ρ | (I + Vᵀ A_t⁻¹ U)⁻¹]
    h = memo[2 * nc:4 * nc].reshape((2, nc))
    K = memo[4 * nc:].reshape((4, 4))
    if not reuse:
        C = wk[4:4 + 2 * nc].reshape((2, nc))   # C_q(q)[:, ρ]ᵀ, then in the template's frame: R_cᵀ C_q R_q
        C[:, :] = 0.0
        rq, rl = split[11], split[12]
        for e in range(rq.shape[0]):
            t, r, p, w = _u(rq[e, 0]), _u(rq[e, 1]), _u(rq[e, 2]), _u(rq[e, 3])
            C[w, r] += cq_coef[t] * q[p]
        for e in range(rl.shape[0]):
            t, r, w = _u(rl[e, 0]), _u(rl[e, 1]), _u(rl[e, 2])
            C[w, r] += cl_coef[t] * F[_u(cl_fn[t])]
        for i in range(nc):
            dC[0, i] = c * C[0, i] + s * C[1, i]
            dC[1, i] = c * C[1, i] - s * C[0, i]
        if phi != 0.0:
            _rotate_cs(dC[0], cpx, cpy, c, -s)
            _rotate_cs(dC[1], cpx, cpy, c, -s)
        for i in range(nc):
            dC[0, i] -= ct[0, i]
            dC[1, i] -= ct[1, i]
        _lam_block(split, dC, h, gd, nq)
        ww00, ww01, ww10, ww11, we00, we01, we10, we11 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        for i in range(nc):             # one pass: the eight sums of the 4×4 system
            d0, d1, c0, c1 = dC[0, i], dC[1, i], col[0, nq + i], col[1, nq + i]
            ww00 += d0 * h[0, i]
            ww01 += d0 * h[1, i]
            ww10 += d1 * h[0, i]
            ww11 += d1 * h[1, i]
            we00 += d0 * c0
            we01 += d0 * c1
            we10 += d1 * c0
            we11 += d1 * c1
        K[0, 0], K[0, 1], K[1, 0], K[1, 1] = we00 + 1.0, we01, we10, we11 + 1.0      # w_aᵀ A⁻¹ e_b
        K[0, 2], K[0, 3], K[1, 2], K[1, 3] = ww00, ww01, ww10, ww11                 # w_aᵀ A⁻¹ w_b
        K[2, 0], K[2, 1], K[3, 0], K[3, 1] = col[0, rot_c], col[1, rot_c], col[0, rot_s], col[1, rot_s]  # e_aᵀ A⁻¹ e_b
        K[2, 2], K[2, 3], K[3, 2], K[3, 3] = we00 + 1.0, we10, we01, we11 + 1.0      # e_aᵀ A⁻¹ w_b
        _invert_small(K, wk[4 + 2 * nc:4 + 2 * nc + 32].reshape((4, 8)))     # kept inverted: applied twice per step
    hw0, hw1, cw0, cw1 = 0.0, 0.0, 0.0, 0.0
    for i in range(nc):
        gi = g[i]
        hw0 += h[0, i] * gi
        hw1 += h[1, i] * gi
        cw0 += col[0, nq + i] * gi
        cw1 += col[1, nq + i] * gi
    y = wk[:4]
    for a in range(4):
        y[a] = -(K[a, 0] * hw0 + K[a, 1] * hw1 + K[a, 2] * cw0 + K[a, 3] * cw1)
    for i in range(nc):
        g[i] += y[2] * dC[0, i] + y[3] * dC[1, i]


@leaf
def _correct(x, lam, acc, d, nq, nc, g_of, c_acc, with_lam, phi, c, s, qpx, qpy, cpx, cpy):
    """Rotate the solve d back into the current frame (φ; c, s its cosine and sine) and subtract it: x, and at the
    acceleration level acc (acc follows q̈) and λ."""
    if phi != 0.0:
        _rotate_cs(d[:nq], qpx, qpy, c, s)
        if g_of == 1:
            _rotate_cs(d[nq:], cpx, cpy, c, s)
    for i in range(nq):
        x[i] -= d[i]
    if g_of == 1:
        for i in range(nq):
            acc[i] -= c_acc * d[i]
        if with_lam:
            for i in range(nc):
                lam[i] -= d[nq + i]


@njit(cache=True)
def projection_level_work(nq, nc):
    """The work array of :func:`_project_level`."""
    return np.empty(nq + nc + 4 + 2 * nc + 32)


@leaf
def _project_level(x, lam, g_of, q, v, a, F, F1, F2, P, split, frame_p, rot_c, rot_s, qpx, qpy, cpx, cpy, sweeps,
                   with_lam, acc, c_acc, g, d, wk, reuse):
    """One mass-orthogonal projection: x += Δx with [[M, C_qᵀ], [C_q, 0]] [Δx; μ] = [0; −g(x)], g the
    velocity (g_of 0) or acceleration (g_of 1) constraints; at the acceleration level μ corrects λ and acc
    follows q̈. ``split``: the cached Pc of :func:`split_columns`. Returns the last |g|∞, whether the sweeps
    stagnated (a stale Pc) and whether the split's memo now holds the Woodbury weights at (q, F). With the ρ
    columns of ``split`` (:func:`woodbury_columns`) one exact solve: the template's inverse plus the rank-4
    (Woodbury) correction of the ρ columns of C_q, no sweeps; ``reuse``: the weights in the memo are this
    (q, F)'s (the velocity level's return, passed to the acceleration level of the same step).
    ``wk``: work (:func:`projection_level_work`)."""
    nq, nc = x.size, g.size
    phi = np.arctan2(q[rot_s], q[rot_c]) - frame_p if rot_c >= 0 else 0.0
    cph, sph = np.cos(phi), np.sin(phi)
    rows = nq + nc if g_of == 1 else nq
    gd = wk[:nq + nc]
    wy = wk[nq + nc:]
    prev = np.inf
    gmax, xmax = _level_rows(g_of, q, v, x, F, F1, F2, P, g)
    col = split[8]
    if col.shape[0] == 2 and rot_c >= 0:
        if gmax <= 1e-15 * xmax:
            return gmax, False, reuse
        if phi != 0.0:
            _rotate_cs(g, cpx, cpy, cph, -sph)
        _woodbury_weights(q, F, P, split, phi, cph, sph, rot_c, rot_s, cpx, cpy, g, gd, wy, reuse)
        y = wy[:4]
        _apply_columns(split, g, d[:rows], gd, g_of == 0)
        for i in range(rows):
            d[i] += y[0] * col[0, i] + y[1] * col[1, i]
        _correct(x, lam, acc, d, nq, nc, g_of, c_acc, with_lam, phi, cph, sph, qpx, qpy, cpx, cpy)
        return gmax, False, True
    for sweep in range(1 + sweeps):
        if sweep > 0:                       # |x|∞ moves by the (tiny) corrections only: keep the first
            gmax = _level_rows(g_of, q, v, x, F, F1, F2, P, g)[0]
        if gmax <= 1e-15 * xmax:            # round-off: projected
            return gmax, False, False
        if sweep > 0 and gmax > 0.5 * prev:
            return gmax, gmax > 1e-9 * xmax, False
        if sweep > 0 and gmax * (gmax / prev) <= 1e-16 * xmax:
            sweeps = sweep                  # the measured contraction puts the next g far below round-off
        prev = gmax
        if phi != 0.0:
            _rotate_cs(g, cpx, cpy, cph, -sph)
        _apply_columns(split, g, d[:rows], gd, g_of == 0)
        _correct(x, lam, acc, d, nq, nc, g_of, c_acc, with_lam, phi, cph, sph, qpx, qpy, cpx, cpy)
        if sweep == sweeps:
            break
    return gmax, False, False


@leaf
def _transpose_times(q, mu, F, P, out):
    """out = C_q(q)ᵀ μ."""
    cq_row, cq_j, cq_k, cq_coef = P[7], P[8], P[9], P[10]
    cl_row, cl_j, cl_coef, cl_fn = P[11], P[12], P[13], P[14]
    out[:] = 0.0
    for t in range(cq_row.size):
        w = cq_coef[t] * mu[cq_row[t]]
        out[cq_j[t]] += w * q[cq_k[t]]
        out[cq_k[t]] += w * q[cq_j[t]]
    for t in range(cl_row.size):
        out[cl_j[t]] += cl_coef[t] * F[cl_fn[t]] * mu[cl_row[t]]


@njit(cache=True)
def _project_level_refined(x, lam, g_of, q, v, F, F1, F2, P, Ainv, A_work, with_lam, acc, c_acc, g, r, y,
                           max_sweeps, pconst, w):
    """The same projection without frame reuse: iterative refinement on the full residual of
    [[M, C_qᵀ], [C_q, 0]] [Δx; μ] = [0; −g(x)] with a possibly stale inverse, which converges to the exact
    (mass-orthogonal) projection; a stale inverse that contracts too slowly is rebuilt at q, in place.
    ``w``: work (2 nq + nc). Returns the number of rebuilds."""
    M = P[0]
    nq, nc = x.size, g.size
    gmax, xmax = _level_rows(g_of, q, v, x, F, F1, F2, P, g)
    if gmax <= 1e-15 * xmax:
        return 0
    x0, dx, mu = w[:nq], w[nq:2 * nq], w[2 * nq:2 * nq + nc]
    x0[:] = x
    mu[:] = 0.0
    rebuilds = 0
    prev = np.inf
    tol = 1e-14 * (xmax + gmax)
    last = False
    for sweep in range(max_sweeps):
        if sweep == 0:                  # x = x0, μ = 0: g is that of the entry, r[:nq] = 0
            for i in range(nc):
                r[nq + i] = -g[i]
            rmax = gmax
        else:
            _transpose_times(q, mu, F, P, y[:nq])
            for i in range(nq):
                dx[i] = x[i] - x0[i]
            np.dot(M, dx, r[:nq])
            for i in range(nq):
                r[i] = -r[i] - y[i]
            if g_of == 0:
                _velocity_rows(q, x, F, F1, P, g)
            else:
                _acceleration_rows(q, v, x, F, F1, F2, P, g)
            r[nq:] = -g
            rmax = 0.0
            for i in range(nq + nc):
                rmax = max(rmax, abs(r[i]))
        if rmax <= tol:
            break
        if sweep > 0 and rmax > PROJECTION_REBUILD_CONTRACTION * prev:
            if rmax <= 1e-11 * (xmax + gmax):      # stagnates at round-off: converged
                break
            projection_inverse(q, F, P, pconst, Ainv, A_work)   # stale: rebuild here, go on from the iterate
            rebuilds += 1
        elif sweep > 0 and rmax * (rmax / prev) <= 0.5 * tol:
            last = True                 # the measured contraction puts the next residual below tol: no check
        prev = rmax
        if sweep == 0:                  # only the constraint columns meet a non-zero r
            for i in range(nq + nc):
                s = 0.0
                for j in range(nc):
                    s += Ainv[i, nq + j] * r[nq + j]
                y[i] = s
        else:
            y[:] = Ainv @ r
        for i in range(nq):
            x[i] += y[i]
        for i in range(nc):
            mu[i] += y[nq + i]
        if last:
            break
    if g_of == 1:
        for i in range(nq):
            acc[i] += c_acc * (x[i] - x0[i])
        if with_lam:
            for i in range(nc):
                lam[i] += mu[i]
    return rebuilds


@njit(cache=True)
def projection_work(nq, nc, pconst, P):
    """Work of :func:`projection_factor` / :func:`_project_level_direct`: (W, Wᵀ, S, pivots, r_of, y, C_q's terms
    as (row, r_of of the column, value)); r_of maps a q position to its row of M_RR⁻¹, a massless one Z[a] to
    −2 − a. A bilinear term of c_q gives two terms of C_q (one per factor), a linear one one."""
    state, Minv, R, Z = pconst
    nr, nz = (R.size, Z.size) if state[0] > 0.0 else (0, 0)
    m = nz + nc
    r_of = np.full(nq, -1, dtype=np.int64)
    for a in range(nr):
        r_of[R[a]] = a
    for a in range(nz):
        r_of[Z[a]] = -2 - a
    cq_row, cq_j, cq_k, cl_row, cl_j = P[7], P[8], P[9], P[11], P[12]
    nquad = cq_row.size if nr > 0 else 0
    nlin = cl_row.size if nr > 0 else 0
    t_row = np.empty(2 * nquad + nlin, dtype=np.int64)
    t_b = np.empty(2 * nquad + nlin, dtype=np.int64)
    for u in range(nquad):
        t_row[2 * u], t_b[2 * u] = cq_row[u], r_of[cq_j[u]]
        t_row[2 * u + 1], t_b[2 * u + 1] = cq_row[u], r_of[cq_k[u]]
    for u in range(nlin):
        t_row[2 * nquad + u], t_b[2 * nquad + u] = cl_row[u], r_of[cl_j[u]]
    return (np.zeros((nr, nc)), np.zeros((nc, nr)), np.zeros((m, m)), np.zeros(m, dtype=np.int64), r_of,
            np.zeros(m), t_row, t_b, np.zeros(2 * nquad + nlin), np.full(2 * nquad + nlin, np.nan), np.zeros((m, m)),
            np.ones(nc, dtype=np.int64))


@leaf
def _lu_in_place(S, piv):
    """LU with partial pivoting of a small dense S, in place (no LAPACK call, no allocation)."""
    n = S.shape[0]
    for c in range(n):
        p = c
        big = abs(S[c, c])
        for r in range(c + 1, n):
            if abs(S[r, c]) > big:
                p, big = r, abs(S[r, c])
        piv[c] = p
        if p != c:
            for k in range(n):
                S[c, k], S[p, k] = S[p, k], S[c, k]
        d = S[c, c]
        if d == 0.0:
            continue                               # singular: the solve gives inf/nan, the step check reports it
        for r in range(c + 1, n):
            f = S[r, c] / d
            if f != 0.0:
                S[r, c] = f
                for k in range(c + 1, n):
                    S[r, k] -= f * S[c, k]
            else:
                S[r, c] = 0.0


@leaf
def _lu_solve(S, piv, y):
    n = S.shape[0]
    for c in range(n):
        p = piv[c]
        if p != c:
            y[c], y[p] = y[p], y[c]
    for r in range(n):
        s = y[r]
        for k in range(r):
            s -= S[r, k] * y[k]
        y[r] = s
    for r in range(n - 1, -1, -1):
        s = y[r]
        for k in range(r + 1, n):
            s -= S[r, k] * y[k]
        y[r] = s / S[r, r]


@leaf
def _copy_square(src, dst):
    for i in range(src.shape[0]):
        for k in range(src.shape[1]):
            dst[i, k] = src[i, k]


@leaf
def projection_factor(q, F, P, pconst, pw):
    """The exact projection's factors at q, once per step for both levels: with M_RR⁻¹ constant (natural
    coordinates), W = M_RR⁻¹ C_Rᵀ from C_q's sparse terms (nnz · nr) and the LU of the Schur complement
    S = [[0, C_Zᵀ], [C_Z, −C_R W]] ((nz + nc)², z the massless coordinates; M_RR regular: pconst's state > 0).
    Loops written out: a call per term costs more than its work (numba passes and reference-counts every
    array of a call: 13 → 0.5 µs for W on pendulum-flexible).
    Rows of C_q whose terms kept their values since the last call (joints on node sets: most of C_q's terms)
    keep their columns of W, and S before its LU (kept in pw[10]) its entries of such rows and columns: each
    entry is summed over the same terms in the same order as from scratch, so the factors are bitwise the same."""
    state, Minv, R, Z = pconst
    W, Wt, S, piv, r_of, y, t_row, t_b, t_c, t_prev, S0, changed = pw
    cq_j, cq_k, cq_coef = P[8], P[9], P[10]
    cl_coef, cl_fn = P[13], P[14]
    nc, nr, nz = W.shape[1], R.size, Z.size
    nquad = cq_j.size
    for u in range(nquad):             # the terms' values at q: ∂(coef q_j q_k)/∂q_j = coef q_k, and /∂q_k
        t_c[2 * u] = cq_coef[u] * q[cq_k[u]]
        t_c[2 * u + 1] = cq_coef[u] * q[cq_j[u]]
    for u in range(t_c.size - 2 * nquad):
        t_c[2 * nquad + u] = cl_coef[u] * F[cl_fn[u]]
    changed[:] = 0
    n_changed = 0
    for t in range(t_c.size):          # a NaN never equals itself: such a row is always rebuilt
        if not t_c[t] == t_prev[t]:
            if changed[t_row[t]] == 0:
                n_changed += 1
            changed[t_row[t]] = 1
            t_prev[t] = t_c[t]
    if n_changed == 0:
        _copy_square(S0, S)
        _lu_in_place(S, piv)
        return
    for k in range(nc):                # Wᵀ[r] += C[r, j] M_RR⁻¹[j]: rows of the symmetric M_RR⁻¹, contiguous
        if changed[k]:
            Wt[k, :] = 0.0
    for t in range(t_c.size):
        b, row, c = t_b[t], t_row[t], t_c[t]
        if b >= 0 and changed[row]:
            for a in range(nr):
                Wt[row, a] += c * Minv[b, a]
    n_ck = 0                           # the changed rows, as a list (piv is free until the LU)
    for k in range(nc):
        if changed[k]:
            piv[n_ck] = k
            n_ck += 1
    for a in range(nr):
        for u in range(n_ck):
            k = piv[u]
            W[a, k] = Wt[k, a]
    for r in range(nc):                # S[nz + r, nz:] −= C[r, j] W[j]; C_Z into its two blocks
        if changed[r]:
            S0[nz + r, :] = 0.0
            for a in range(nz):
                S0[a, nz + r] = 0.0
        else:
            for u in range(n_ck):
                S0[nz + r, nz + piv[u]] = 0.0
    for t in range(t_c.size):
        b, row, c = t_b[t], t_row[t], t_c[t]
        if changed[row]:
            if b >= 0:
                for k in range(nc):
                    S0[nz + row, nz + k] -= c * W[b, k]
            elif b <= -2:
                S0[nz + row, -2 - b] += c
                S0[-2 - b, nz + row] += c
        elif b >= 0:
            for u in range(n_ck):
                k = piv[u]
                S0[nz + row, nz + k] -= c * W[b, k]
    _copy_square(S0, S)
    _lu_in_place(S, piv)


@leaf
def _project_level_direct(x, lam, g_of, q, v, F, F1, F2, P, pconst, pw, with_lam, acc, c_acc, g):
    """x += Δx with [[M, C_qᵀ], [C_q, 0]] [Δx; μ] = [0; −g(x)] in one exact solve with the factors of
    :func:`projection_factor`: S [Δx_Z; μ] = [0; −g], Δx_R = −W μ; at the acceleration level μ corrects λ
    and acc follows q̈."""
    state, Minv, R, Z = pconst
    W, Wt, S, piv, r_of, y = pw[:6]
    nq, nc = x.size, g.size
    gmax, xmax = _level_rows(g_of, q, v, x, F, F1, F2, P, g)
    if gmax <= 1e-15 * xmax:
        return
    nz = Z.size
    y[:nz] = 0.0
    for i in range(nc):
        y[nz + i] = -g[i]
    _lu_solve(S, piv, y)
    for a in range(nz):
        x[Z[a]] += y[a]
        if g_of == 1:
            acc[Z[a]] += c_acc * y[a]
    for a in range(R.size):
        s = 0.0
        for k in range(nc):
            s -= W[a, k] * y[nz + k]
        x[R[a]] += s
        if g_of == 1:
            acc[R[a]] += c_acc * s
    if g_of == 1 and with_lam:
        for i in range(nc):
            lam[i] += y[nz + i]


@leaf
def _rotate(x, px, py, phi):
    _rotate_cs(x, px, py, np.cos(phi), np.sin(phi))


@leaf
def _rotate_cs(x, px, py, c, s):
    """The pairs (px, py) of x turned by the angle whose cosine and sine are c, s (one cos/sin per step for all
    of a projection's turns: cos and sin of −φ are cos φ and −sin φ to the bit)."""
    for i in range(px.size):
        a, b = _u(px[i]), _u(py[i])
        xa, ya = x[a], x[b]
        x[a] = c * xa - s * ya
        x[b] = s * xa + c * ya


@njit(cache=True)
def active_functions(F):
    """Columns whose value is non-zero at this step (most DEM patterns are idle at any step)."""
    return _active_functions(F, np.empty(F.size, dtype=np.int64))


@njit(cache=True)
def _active_functions(F, idx):
    """:func:`active_functions` into ``idx`` (work, F.size): a view of it."""
    n = 0
    for f in range(F.size):
        if F[f] != 0.0:
            idx[n] = f
            n += 1
    return idx[:n]


@njit(cache=True)
def work_arrays(nq, nc, n_lin, n_cl):
    """Work arrays of :func:`newton_step`; ``n_lin``: entries of the loads linear in q (P[25].size), ``n_cl``: the
    linear constraint terms (P[11].size)."""
    n = nq + nc
    return (np.empty(n), np.empty(nq), np.empty(nq), np.empty(n), np.empty(nq), np.empty(nc), np.zeros(4),
            np.empty((nq, nq)), np.zeros(3), np.empty(n_lin), np.empty(n_cl))


@njit(cache=True)
def _constant_block_inverse(P, beta_p, gamma_p, A0inv, state):
    """A0⁻¹, A0 = M + (K + γ'D)/β' (constant for a run); state[0] = 1 usable, −1 singular (then full inverses)."""
    M, k_r, k_c, k_v, d_r, d_c, d_v = P[0], P[1], P[2], P[3], P[4], P[5], P[6]
    A0 = M.copy()
    for t in range(k_r.size):
        A0[k_r[t], k_c[t]] += k_v[t] / beta_p
    for t in range(d_r.size):
        A0[d_r[t], d_c[t]] += gamma_p * d_v[t] / beta_p
    state[0] = -1.0
    if not np.all(np.isfinite(A0)) or np.linalg.matrix_rank(A0) < A0.shape[0]:
        return
    A0inv[:, :] = np.linalg.inv(A0)
    err = np.abs(A0 @ A0inv - np.eye(A0.shape[0])).max()
    if np.isfinite(err) and err <= 1e-8:
        state[0] = 1.0


@njit(cache=True)
def _solve_rows(T, X):
    """X ← T⁻¹X for a small T, by rows (LU with partial pivoting in place of T): np.linalg.solve's copies and
    checks cost 5 µs on a 12 × 34 system of slider-crank-flexible's refresh, its arithmetic 1."""
    s, m = X.shape
    piv = np.empty(s, dtype=np.int64)
    _lu_in_place(T, piv)
    for c in range(s):
        p = piv[c]
        if p != c:
            for i in range(m):
                X[c, i], X[p, i] = X[p, i], X[c, i]
    for r in range(s):
        for k in range(r):
            f = T[r, k]
            for i in range(m):
                X[r, i] -= f * X[k, i]
    for r in range(s - 1, -1, -1):
        for k in range(r + 1, s):
            f = T[r, k]
            for i in range(m):
                X[r, i] -= f * X[k, i]
        d = T[r, r]
        for i in range(m):
            X[r, i] /= d


@njit(cache=True)
def schur_inverse(q, lam, F, active_fns, P, beta_p, A0inv, Jinv):
    """J⁻¹ of :func:`iteration_matrix` from the constant A0⁻¹: the λ-Hessian as a Woodbury update on its few
    coordinates, the constraint rows as a Schur complement (nc × nc), ~nnz(C)·nq + nq²·nc + nc³ instead of
    (nq + nc)³. Returns False (Jinv untouched) where that does not pay: loads linear in q active."""
    cq_row, cq_j, cq_k, cq_coef = P[7], P[8], P[9], P[10]
    cl_row, cl_j, cl_coef, cl_fn = P[11], P[12], P[13], P[14]
    ql_ptr = P[21]
    for f in active_fns:
        if ql_ptr[f + 1] > ql_ptr[f]:
            return False
    nq, nc = q.size, lam.size
    # A⁻¹ = A0⁻¹ − A0⁻¹[:, S] (I + E A0⁻¹[S, S])⁻¹ E A0⁻¹[S, :], E = H(λ)/β' on the coordinates S
    pos = np.full(nq, -1, dtype=np.int64)
    s = 0
    for t in range(cq_row.size):
        if lam[cq_row[t]] != 0.0:
            for j in (cq_j[t], cq_k[t]):
                if pos[j] < 0:
                    pos[j] = s
                    s += 1
    if s > 0:
        idx = np.empty(s, dtype=np.int64)
        for j in range(nq):
            if pos[j] >= 0:
                idx[pos[j]] = j
        E = np.zeros((s, s))
        for t in range(cq_row.size):
            w = cq_coef[t] * lam[cq_row[t]] / beta_p
            if w != 0.0:
                E[pos[cq_j[t]], pos[cq_k[t]]] += w
                E[pos[cq_k[t]], pos[cq_j[t]]] += w
        rows = np.empty((s, nq))
        for a in range(s):
            rows[a] = A0inv[idx[a]]
        X = E @ rows
        T = np.eye(s)
        for a in range(s):
            for b in range(s):
                T[a, b] += X[a, idx[b]]
        _solve_rows(T, X)                 # X ← T⁻¹ E A0⁻¹[S, :]
        cols = np.empty((nq, s))
        for a in range(s):
            cols[:, a] = A0inv[:, idx[a]]
        Ainv = A0inv - cols @ X
    else:
        Ainv = A0inv.copy()
    C = np.zeros((nc, nq))
    for t in range(cq_row.size):
        C[cq_row[t], cq_j[t]] += cq_coef[t] * q[cq_k[t]]
        C[cq_row[t], cq_k[t]] += cq_coef[t] * q[cq_j[t]]
    for t in range(cl_row.size):
        C[cl_row[t], cl_j[t]] += cl_coef[t] * F[cl_fn[t]]
    W = Ainv @ np.ascontiguousarray(C.T)  # A⁻¹ C_qᵀ
    V = C @ Ainv                          # C_q A⁻¹
    Sinv = np.linalg.inv(C @ W)
    SV = Sinv @ V
    Jinv[:nq, :nq] = Ainv - W @ SV
    Jinv[:nq, nq:] = W @ Sinv
    Jinv[nq:, :nq] = SV
    Jinv[nq:, nq:] = -Sinv
    return True


@njit(cache=True)
def corotational_bases(q, v, a, acc, px, py, W, h, bt, gm, am, af, q_base, v_base, acc_base, u):
    """The step's bases in the frame turning at W, anchored at t_n (SPEC §10 free spin): y = q, ẏ = q̇ − WJq,
    ÿ = q̈ − 2WJẏ + W²y, acc alike on the q pairs (px < nq); u: the Newton guess ÿ_n."""
    nq = q.size
    for k in range(nq):
        v_base[k] = v[k]
        u[k] = a[k]
        acc_base[k] = acc[k]
    for t in range(px.size):
        x, y = px[t], py[t]
        if x >= nq or y >= nq:
            continue
        dx_, dy_ = v[x] + W * q[y], v[y] - W * q[x]
        v_base[x], v_base[y] = dx_, dy_
        u[x] = a[x] + 2 * W * dy_ + W * W * q[x]
        u[y] = a[y] - 2 * W * dx_ + W * W * q[y]
        acc_base[x] = acc[x] + 2 * W * dy_ + W * W * q[x]
        acc_base[y] = acc[y] - 2 * W * dx_ + W * W * q[y]
    for k in range(nq):
        accy = acc_base[k]
        q_base[k] = q[k] + h * v_base[k] + h * h * (0.5 - bt) * accy
        v_base[k] = v_base[k] + h * (1 - gm) * accy
        acc_base[k] = (af * u[k] - am * accy) / (1 - am)


@njit(cache=True)
def corotational_unpack(u, q_base, v_base, acc_base, px, py, W, h, bt, gm, c_acc, q, v, a, acc, with_acc):
    """(q, q̇, q̈[, acc]) in the inertial frame from u = ÿ_{n+1}: the Newmark/α relations on y, then x = R(Wh) y,
    ẋ = R(ẏ + WJy), ẍ = R(ÿ + 2WJẏ − W²y) on the pairs."""
    nq = u.size
    cph, sph = np.cos(W * h), np.sin(W * h)
    for k in range(nq):
        acc1 = acc_base[k] + c_acc * u[k]
        q[k] = q_base[k] + h * h * bt * acc1
        v[k] = v_base[k] + h * gm * acc1
        a[k] = u[k]
        if with_acc:
            acc[k] = acc1
    for t in range(px.size):
        x, y = px[t], py[t]
        if x >= nq or y >= nq:
            continue
        yx, yy, dx_, dy_ = q[x], q[y], v[x], v[y]
        q[x], q[y] = cph * yx - sph * yy, sph * yx + cph * yy
        vx, vy = dx_ - W * yy, dy_ + W * yx
        v[x], v[y] = cph * vx - sph * vy, sph * vx + cph * vy
        ax, ay = a[x] - 2 * W * dy_ - W * W * yx, a[y] + 2 * W * dx_ - W * W * yy
        a[x], a[y] = cph * ax - sph * ay, sph * ax + cph * ay
        if with_acc:
            ax, ay = acc[x] - 2 * W * dy_ - W * W * yx, acc[y] + 2 * W * dx_ - W * W * yy
            acc[x], acc[y] = cph * ax - sph * ay, sph * ax + cph * ay


@njit(cache=True)
def newton_step(a, lam, q_base, v_base, acc_base, F, P, Jinv, group, px, py, ints, floats, active_fns, work):
    """Modified Newton on (q̈, λ) from the guess (a, lam), in place. Returns (status, iterations, norms).

    ints = [rot_c, rot_s (positions of cos/sin of the rotating frame, -1: no frame reuse), max_iter, fresh]
    floats = [h, c_acc, β, β', γ, frame angle of Jinv, rtol, atol, contractivity, γ' = γ/(βh), constraint
    tolerance of convergence (|c|∞ before the last increment)[, W]]: with W ≠ 0 the unknown is ÿ of the frame turning
    at W (:func:`corotational_unpack`), and the q part of the increment is turned back by −Wh (modified Newton).
    group: 0 for frame coordinates, 1 for flexible ones (convergence is judged per group).
    Without frame reuse a stale ``Jinv`` is rebuilt here, in place, at the current iterate (norms[3] counts
    the rebuilds); with it, REFRESH hands that to the caller, which keeps the frame-rotation cache.
    ``active_fns``: :func:`active_functions` of F; ``work``: (rhs, q, v, dx, res, c, norms, A0⁻¹, [its state,
    iterations beyond a fresh matrix's since the last refresh, the iterations of the first step after it (−1:
    not yet seen)], the linear loads' entries) of :func:`work_arrays`, reused across steps.
    """
    status, it = _newton_iterations(a, lam, q_base, v_base, acc_base, F, P, Jinv, group, px, py, ints, floats,
                                    active_fns, work, 1, ints[3] != 0)
    while status == REBUILD:
        _rebuild_matrix(a, lam, q_base, acc_base, F, P, Jinv, floats, active_fns, work)
        status, it = _newton_iterations(a, lam, q_base, v_base, acc_base, F, P, Jinv, group, px, py, ints, floats,
                                        active_fns, work, it + 1, True)
    return status, it, work[6]


@_intrinsic
def _gemv_c(typingctx, A, x, out):
    """out = A x for a C-ordered float64 A by the BLAS call that np.dot(A, x, out) makes (numba's dgemv with A
    read transposed), without numba's runtime: a leaf may call it, and the bits are np.dot's."""
    from numba.np import linalg as _linalg
    _linalg.ensure_blas()

    def codegen(context, builder, sig, args):
        a = context.make_array(sig.args[0])(context, builder, args[0])
        v = context.make_array(sig.args[1])(context, builder, args[1])
        o = context.make_array(sig.args[2])(context, builder, args[2])
        shapes = _cgutils.unpack_tuple(builder, a.shape)
        _linalg.call_xxgemv(context, builder, True, sig.args[0], shapes, a.data, v.data, o.data)
        return context.get_dummy_value()
    return _types.none(A, x, out), codegen


@leaf
def _matvec(A, x, out):
    """out = A x, bitwise np.dot(A, x, out) (A C-ordered)."""
    if A.shape[0] == 0 or A.shape[1] == 0:
        out[:] = 0.0
        return
    _gemv_c(A, x, out)


@njit(cache=True)
def _rebuild_matrix(a, lam, q_base, acc_base, F, P, Jinv, floats, active_fns, work):
    """Without frame reuse: the stale iteration matrix rebuilt in place at the iterate's q, λ (Schur complement
    on the constant block's inverse, or a fresh inverse); counted in norms[3]."""
    h, c_acc, bt, beta_p, gamma_p = floats[0], floats[1], floats[2], floats[3], floats[9]
    q, norms, A0inv, a0_state = work[1], work[6], work[7], work[8]
    nq = a.size
    n = nq + lam.size
    for i in range(nq):
        q[i] = q_base[i] + h * h * bt * (acc_base[i] + c_acc * a[i])
    if a0_state[0] == 0.0:
        _constant_block_inverse(P, beta_p, gamma_p, A0inv, a0_state)
    if not (a0_state[0] > 0.0 and schur_inverse(q, lam, F, active_fns, P, beta_p, A0inv, Jinv)):
        J = np.empty((n, n))
        iteration_matrix(q, lam, F, active_fns, P, beta_p, gamma_p, J)
        Jinv[:, :] = np.linalg.inv(J)
    norms[3] += 1.0


@leaf
def _newton_iterations(a, lam, q_base, v_base, acc_base, F, P, Jinv, group, px, py, ints, floats, active_fns, work,
                       it0, fresh):
    """The iterations of :func:`newton_step` from ``it0`` (1: a new step; more: after a rebuild, with ``fresh``).
    Returns (status, iteration); REBUILD: the caller rebuilds the matrix (:func:`_rebuild_matrix`), then calls
    again from the next iteration. No reference counting (:data:`leaf`): once per step, ~50 array arguments."""
    rot_c, rot_s, max_iter = ints[0], ints[1], ints[2]
    h, c_acc, bt, beta_p, gm, frame0 = floats[0], floats[1], floats[2], floats[3], floats[4], floats[5]
    rtol, atol, contractivity, gamma_p, ctol = floats[6], floats[7], floats[8], floats[9], floats[10]
    W = floats[11] if floats.size > 11 else 0.0
    nq = a.size
    nc = lam.size
    n = nq + nc
    rhs, q, v, dx, res, c, norms, A0inv, a0_state, lin, cl_val = work
    (M, k_r, k_c, k_v, d_r, d_c, d_v, cq_row, cq_j, cq_k, cq_coef, cl_row, cl_j, cl_coef, cl_fn,
     cc_row, cc_coef, cc_fn, ql_row, ql_j, ql_coef, ql_ptr, qc_row, qc_coef, qc_ptr) = P[:25]
    lu_row, lu_j = P[25], P[26]      # the loads linear in q, per distinct entry: lin (once per step)
    if it0 == 1:
        _linear_loads(F, active_fns, P, lin)
        for t in range(cl_row.size):     # the linear constraint terms at this step's F, once per step
            cl_val[t] = cl_coef[t] * F[cl_fn[t]]
        norms[:] = 0.0
    err_prev = np.inf
    refreshed = fresh
    a_in = dx[:nq]                 # W ≠ 0: the inertial q̈ (dx is free until the solve)
    for it in range(it0, max_iter + 1):
        if W != 0.0:
            corotational_unpack(a, q_base, v_base, acc_base, px, py, W, h, bt, gm, c_acc, q, v, a_in, a_in, False)
        else:
            for i in range(nq):
                acc = acc_base[i] + c_acc * a[i]
                q[i] = q_base[i] + h * h * bt * acc
                v[i] = v_base[i] + h * gm * acc
        # rhs = −(M a + D v + K q + C_qᵀ λ − Q) and −β' c(q): written here, not called (a call passes ~35
        # arrays, each reference-counted: 15 % of a step on a 7-mode set)
        _matvec(M, a_in if W != 0.0 else a, res)          # into the work array: no temporary per iteration
        for t in range(k_r.size):
            res[k_r[t]] += k_v[t] * q[k_c[t]]
        for t in range(d_r.size):
            res[d_r[t]] += d_v[t] * v[d_c[t]]
        for u in range(lu_row.size):
            res[lu_row[u]] -= lin[u] * q[lu_j[u]]
        for f in active_fns:
            value = F[f]
            for t in range(qc_ptr[f], qc_ptr[f + 1]):
                res[qc_row[t]] -= qc_coef[t] * value
        c[:] = 0.0
        for t in range(cq_row.size):
            r, j, k, cf = cq_row[t], cq_j[t], cq_k[t], cq_coef[t]
            c[r] += cf * q[j] * q[k]
            res[j] += cf * q[k] * lam[r]
            res[k] += cf * q[j] * lam[r]
        for t in range(cl_row.size):
            r, j = cl_row[t], cl_j[t]
            cf = cl_val[t]
            c[r] += cf * q[j]
            res[j] += cf * lam[r]
        for t in range(cc_row.size):
            c[cc_row[t]] += cc_coef[t] * F[cc_fn[t]]
        for i in range(nq):
            rhs[i] = -res[i]
        for i in range(nc):
            rhs[nq + i] = -beta_p * c[i]
        rmax = 0.0
        for i in range(n):
            if not np.isfinite(rhs[i]):
                return NOT_FINITE, it
            if i < nq and abs(rhs[i]) > rmax:
                rmax = abs(rhs[i])
        gmax = 0.0
        for i in range(nq, n):
            gmax = max(gmax, abs(rhs[i]) / beta_p)
        phi = 0.0
        if rot_c >= 0:
            phi = np.arctan2(q[rot_s], q[rot_c]) - frame0
            _rotate(rhs, px, py, -phi)
        _matvec(Jinv, rhs, dx)      # into the work array
        if rot_c >= 0:
            _rotate(dx, px, py, phi)
        if W != 0.0:               # ∂q/∂ÿ ≈ h²βc R(Wh): the q part back into the turning frame
            cw, sw = np.cos(W * h), np.sin(W * h)
            for t in range(px.size):
                x, y = px[t], py[t]
                if x < nq and y < nq:
                    dx[x], dx[y] = cw * dx[x] + sw * dx[y], -sw * dx[x] + cw * dx[y]
        dq0, q0, dq1, q1 = 0.0, 0.0, 0.0, 0.0
        for i in range(nq):
            a[i] += dx[i]
            dqi = abs(dx[i]) / beta_p
            qi = abs(q[i])
            if group[i] == 0:
                dq0 = max(dq0, dqi)
                q0 = max(q0, qi)
            else:
                dq1 = max(dq1, dqi)
                q1 = max(q1, qi)
        for i in range(nq, n):
            lam[i - nq] += dx[i]
        err = dq0 / (rtol * q0 + atol)
        err = max(err, dq1 / (rtol * q1 + atol))
        norms[0], norms[1], norms[2] = rmax, gmax, err
        if not np.isfinite(err):
            return NOT_FINITE, it
        # increments and constraints (small increments alone let c drift); a stale matrix without frame reuse
        # must show its contraction once (a second iteration) before one increment counts as convergence
        contraction = err / err_prev if err_prev > 0.0 else 0.0     # err_prev 0: nothing moved
        if err <= 1.0 and gmax <= ctol and (it > 1 or fresh or rot_c >= 0) and (
                fresh or rot_c >= 0 or contraction * err <= STALE_REMAINING):
            if rot_c < 0:
                if refreshed:                           # the next step counts a fresh matrix's iterations
                    a0_state[1], a0_state[2] = 0.0, -1.0
                elif a0_state[2] < 0.0:
                    a0_state[2] = it
                else:
                    a0_state[1] += max(0.0, it - a0_state[2])
            return CONVERGED, it
        err_prev = err
        if not fresh and (contraction > contractivity or (rot_c < 0 and (
                contraction > STALE_REFRESH_CONTRACTION or a0_state[1] >= REFRESH_COST_ITERATIONS))):
            if rot_c >= 0:
                return REFRESH, it
            return REBUILD, it         # the iterate's q, λ: the caller rebuilds the matrix there
    return NOT_CONVERGED, max_iter


@leaf
def predicted_energy(q, a, rho_pos, frame_pos, inertia_t, modal_loads, i, omega, z, f, predicted):
    """The predictive rule's ½ max(f_k², f_k,next²)/ω_k² for every mode, f_k = φ_kᵀ f̄ (the table ``modal_loads``
    at steps i and i + 1) − ρᵀ M_γk,frame q̈_frame, in place (f: f_k at step i). ``inertia_t`` (r · frame size, m):
    M_γ,frame regrouped so that the frame's inertia is a few contiguous axpys over the modes; z: work
    (r · frame size), ρ ⊗ q̈_frame."""
    r, nf = rho_pos.size, frame_pos.size
    for c in range(r):
        rho = q[rho_pos[c]]
        for k in range(nf):
            z[c * nf + k] = rho * a[frame_pos[k]]
    m = omega.size
    f[:] = 0.0
    for j in range(r * nf):
        zj = z[j]
        row = inertia_t[j]
        for mode in range(m):
            f[mode] += row[mode] * zj
    nxt = min(i + 1, modal_loads.shape[0] - 1)      # the coming step's load is known: wake before it acts
    now = modal_loads[i]
    then = modal_loads[nxt]
    for mode in range(m):
        inertial = f[mode]
        fk = now[mode] - inertial
        fn = then[mode] - inertial
        f[mode] = fk
        predicted[mode] = 0.5 * max(fk * fk, fn * fn) / (omega[mode] * omega[mode])


@njit(cache=True)
def integrate(q, v, a, acc, lam, P, F_table, t_table, Jinv, group, px, py, ints, floats, selection, basis, bound,
              rec, i0, i1, projection):
    """Steps i0..i1-1 of a run on tabulated time functions, recording as it goes.

    Returns (status, i, iterations, norms, previous_total): DONE after step i1-1; SELECT after step i
    when the basis may change its active set (the Python basis decides); REFRESH / NOT_CONVERGED /
    NOT_FINITE before step i, with the state left at step i-1.
    ints, floats: as :func:`newton_step`, floats extended by [α_m, α_f], ints optionally by [co-rotational (1: a
    free frame, each step in the frame turning at its spin, :func:`corotational_bases`; 2: a driven frame, turning at
    the drive's θ̇), the drive's cos θ and sin θ function indices].
    selection = [rule (0 none, 1 predictive, 2 seed), threshold_abs, threshold_rel, previous total energy,
    hysteresis (predictive: drop below threshold / hysteresis), constraint tolerance]; a converged step
    whose constraints exceed the tolerance (CONSTRAINTS_VIOLATED) or whose deflection bound Σ|δ_k| max|φ_k|
    of a body exceeds its limit (TOO_LARGE) stops the run, step i not kept.
    basis = (active modes, δ positions, ρ positions, frame positions, ω, dwell_until, external modal loads
    φ_kᵀ f̄ per step (n_steps, m), M_γ,frame as (r · frame size, m), see :func:`predicted_energy`) of the body
    whose basis may change; bound = (δ positions, max|φ|/limit, body);
    rec = (δ, δ̇, active, residual, energy, q positions, q record, v record, λ positions, λ record).
    projection = (Pc = [[M, C_qᵀ], [C_q, 0]]⁻¹[:, nq:], its frame angle, F' table, F'' table, q pairs, λ pairs,
    [project, sweeps, project λ]): after each converged step q̇ and (q̈, λ) are projected onto the velocity and
    acceleration constraints (SPEC §10): with frame reuse from the rotated Pc; without it in one exact solve per
    level from the step's own factors (:func:`projection_factor`), or, where M has no well-conditioned regular
    block, by refinement with Pc the full inverse, rebuilt here when stale.
    """
    Pc, frame_p_arr, F1_table, F2_table, qpx, qpy, cpx, cpy, pflags, split = projection
    project, sweeps, with_lam = pflags[0] != 0, pflags[1], pflags[2] != 0
    active, delta_pos, rho_pos, frame_pos, omega, dwell_until, modal_loads, mass_gamma_frame = basis
    bound_pos, bound_w, bound_body = bound
    rec_delta, rec_delta_dot, rec_active, rec_residual, rec_energy, rq_pos, rec_q, rv_rec, rl_pos, rec_lam = rec
    h, c_acc, bt, gm = floats[0], floats[1], floats[2], floats[4]
    am, af = floats[11], floats[12]
    drive_threshold = floats[13] if floats.size > 13 else 0.0
    nq, m = q.size, omega.size
    nc = lam.size
    ma = delta_pos.size
    r = rho_pos.size
    rule = int(selection[0])
    thr_abs, thr_rel, previous_total, hysteresis = selection[1], selection[2], selection[3], selection[4]
    step_floats = np.zeros(12)
    step_floats[:11] = floats[:11]
    step_ints = ints.copy()
    corot = ints.size > 4 and ints[4] != 0 and ints[0] >= 0
    driven = corot and ints[4] == 2 and ints.size > 6      # a driven frame: W = θ̇ of the drive at the step's end
    rc, rs = ints[0], ints[1]
    a_new = np.empty(nq)
    lam_new = np.empty(nc)
    q_base = np.empty(nq)
    v_base = np.empty(nq)
    acc_base = np.empty(nq)
    n_bodies = 0
    for k in range(bound_body.size):
        n_bodies = max(n_bodies, bound_body[k] + 1)
    body_bound = np.zeros(max(n_bodies, 1))
    iterations = 0
    refreshes = 0.0
    norms = np.zeros(4)
    work = work_arrays(nq, nc, P[25].size, P[11].size)
    fn_work = np.empty(F_table.shape[1], dtype=np.int64)
    c_work = np.empty(nc)
    g_work = np.empty(nc)
    d_work = np.empty(nq + nc)
    pl_work = projection_level_work(nq, nc)
    refine = project and ints[0] < 0
    pconst = projection_constants(P, nq, refine)
    refine = refine and pconst[0][0] <= 0.0
    d2_work = np.empty(nq + nc)
    w_work = np.empty(2 * nq + nc)
    A_work = np.empty((nq + nc, nq + nc)) if refine else np.empty((0, 0))
    pw = (projection_work(nq, nc, pconst, P) if (project and ints[0] < 0 and not refine)
          else projection_work(0, 0, pconst, P))
    z_work = np.empty(r * frame_pos.size)
    f_work = np.empty(m)
    p_work = np.empty(m)
    for i in range(i0, i1):
        W = 0.0
        if driven:                 # cos θ (sin θ)' − sin θ (cos θ)' = θ̇ (exactly 0 at rest: the landed step)
            fc, fs = ints[5], ints[6]
            W = F_table[i, fc] * F1_table[i, fs] - F_table[i, fs] * F1_table[i, fc]
            if abs(W) * h < drive_threshold:       # GeneralizedAlpha.driven_rate: the landed relations
                W = 0.0
        elif corot:
            W = (q[rc] * v[rs] - q[rs] * v[rc]) / (q[rc] * q[rc] + q[rs] * q[rs])
        step_floats[11] = W
        if W != 0.0:
            corotational_bases(q, v, a, acc, qpx, qpy, W, h, bt, gm, am, af, q_base, v_base, acc_base, a_new)
        else:
            for k in range(nq):
                q_base[k] = q[k] + h * v[k] + h * h * (0.5 - bt) * acc[k]
                v_base[k] = v[k] + h * (1 - gm) * acc[k]
                acc_base[k] = (af * a[k] - am * acc[k]) / (1 - am)
                a_new[k] = a[k]
        lam_new[:] = lam
        F = F_table[i]
        fns = _active_functions(F, fn_work)
        status, its = _newton_iterations(a_new, lam_new, q_base, v_base, acc_base, F, P, Jinv, group, px, py,
                                         step_ints, step_floats, fns, work, 1, step_ints[3] != 0)
        while status == REBUILD:       # newton_step's loop, here: calling it would refcount ~50 arrays a step
            _rebuild_matrix(a_new, lam_new, q_base, acc_base, F, P, Jinv, step_floats, fns, work)
            status, its = _newton_iterations(a_new, lam_new, q_base, v_base, acc_base, F, P, Jinv, group, px, py,
                                             step_ints, step_floats, fns, work, its + 1, True)
        norms = work[6]
        iterations += its
        refreshes += norms[3]
        norms[3] = refreshes
        if status != CONVERGED:
            return status, i, iterations, norms.copy(), previous_total
        step_ints[3] = 0
        if W != 0.0:
            corotational_unpack(a_new, q_base, v_base, acc_base, qpx, qpy, W, h, bt, gm, c_acc, q, v, a, acc, True)
        else:
            for k in range(nq):
                acc[k] = acc_base[k] + c_acc * a_new[k]
                q[k] = q_base[k] + h * h * bt * acc[k]
                v[k] = v_base[k] + h * gm * acc[k]
                a[k] = a_new[k]
        lam[:] = lam_new
        if project and nc > 0 and ints[0] < 0 and pconst[0][0] > 0.0:
            projection_factor(q, F, P, pconst, pw)
            for level in range(2):
                _project_level_direct(v if level == 0 else a, lam, level, q, v, F, F1_table[i], F2_table[i], P,
                                      pconst, pw, with_lam, acc, c_acc, g_work)
        elif project and nc > 0 and ints[0] < 0:
            for level in range(2):
                refreshes += _project_level_refined(v if level == 0 else a, lam, level, q, v, F, F1_table[i],
                                                    F2_table[i], P, Pc, A_work, with_lam, acc, c_acc, g_work,
                                                    d_work, d2_work, 8 + sweeps, pconst, w_work)
        elif project and nc > 0:
            weighted = False
            for level in range(2):
                weighted = _project_level(v if level == 0 else a, lam, level, q, v, a, F, F1_table[i], F2_table[i],
                                          P, split, frame_p_arr[0], ints[0], ints[1], qpx, qpy, cpx, cpy, sweeps,
                                          with_lam, acc, c_acc, g_work, d_work, pl_work, weighted)[2]
        rec_residual[i] = _constraint_max(q, F, P, c_work)
        if not rec_residual[i] <= selection[5]:
            norms[1] = rec_residual[i]
            return CONSTRAINTS_VIOLATED, i, iterations, norms, previous_total
        body_bound[:] = 0.0
        for k in range(bound_pos.size):
            body_bound[bound_body[k]] += abs(q[bound_pos[k]]) * bound_w[k]
        for b in range(body_bound.size):
            if body_bound[b] > 1.0:             # Σ|δ_k| max|φ_k| bounds every nodal deflection
                norms[2] = body_bound[b]
                return TOO_LARGE, i, iterations, norms, previous_total
        for k in range(rq_pos.size):
            if rq_pos[k] >= 0:
                rec_q[i, k] = q[rq_pos[k]]
                rv_rec[i, k] = v[rq_pos[k]]
        for k in range(rl_pos.size):
            if rl_pos[k] >= 0:
                rec_lam[i, k] = lam[rl_pos[k]]
        total = 0.0
        for k in range(ma):
            mode = active[k]
            dk, vk = q[delta_pos[k]], v[delta_pos[k]]
            rec_delta[i, mode] = dk
            rec_delta_dot[i, mode] = vk
            rec_active[i, mode] = True
            e = 0.5 * vk * vk + 0.5 * (omega[mode] * dk) ** 2
            rec_energy[i, mode] = e
            total += e
        if rule == 0:
            continue
        thr = max(thr_abs, thr_rel * total)
        if rule == 2:
            rising = total > previous_total
            previous_total = total
            if rising and ma < m:
                return SELECT, i, iterations, norms, previous_total
            if not rising:
                for k in range(ma):
                    e = rec_energy[i, active[k]]
                    if e < thr:                      # the seed rule is blind to loads: see VariableBasis.select
                        return SELECT, i, iterations, norms, previous_total
            continue
        # predictive: quasi-static modal load energy of every mode (:func:`predicted_energy`)
        predicted_energy(q, a, rho_pos, frame_pos, mass_gamma_frame, modal_loads, i, omega, z_work, f_work, p_work)
        drop = thr / hysteresis
        for k in range(ma):
            mode = active[k]
            e = rec_energy[i, mode]
            p = p_work[mode]
            if (e < drop or e <= 0.0) and (p < drop or p <= 0.0) and dwell_until[mode] <= t_table[i]:
                return SELECT, i, iterations, norms, previous_total
        for mode in range(m):
            if p_work[mode] > thr and not rec_active[i, mode]:
                return SELECT, i, iterations, norms, previous_total
    return DONE, i1, iterations, norms.copy(), previous_total


# ---- the variable basis inside the compiled loop (SPEC §4): the set changes without a return to Python -------------
FLOP_FRESH = 2.0          # a LAPACK inverse costs about 2 n³ flops (LU + inversion); the updates below count theirs


@njit(cache=True)
def _set_unknowns(active_mask, delta_f, gamma_f, rows_f, nqf, ncf):
    """(keep_q, keep_c, qmap, cmap, S) of the active set: its coordinates and rows in full numbering, their
    positions (−1: dropped), and its [q; λ] unknowns in the full [q; λ] (sorted)."""
    kq = np.ones(nqf, dtype=np.bool_)
    kc = np.ones(ncf, dtype=np.bool_)
    for k in range(active_mask.size):
        if not active_mask[k]:
            kq[delta_f[k]] = False
            for c in range(gamma_f.shape[1]):
                kq[gamma_f[k, c]] = False
                kc[rows_f[k, c]] = False
    qmap = np.full(nqf, -1, dtype=np.int64)
    cmap = np.full(ncf, -1, dtype=np.int64)
    nq = 0
    for i in range(nqf):
        if kq[i]:
            qmap[i] = nq
            nq += 1
    nc = 0
    for i in range(ncf):
        if kc[i]:
            cmap[i] = nc
            nc += 1
    keep_q = np.empty(nq, dtype=np.int64)
    keep_c = np.empty(nc, dtype=np.int64)
    S = np.empty(nq + nc, dtype=np.int64)
    for i in range(nqf):
        if qmap[i] >= 0:
            keep_q[qmap[i]] = i
            S[qmap[i]] = i
    for i in range(ncf):
        if cmap[i] >= 0:
            keep_c[cmap[i]] = i
            S[nq + cmap[i]] = nqf + i
    return keep_q, keep_c, qmap, cmap, S


@njit(cache=True)
def _keep2(a, b, ma, mb):
    """Positions t with ma[a[t]] ≥ 0 and mb[b[t]] ≥ 0 (mb may be None-like: size 0 skips it)."""
    out = np.empty(a.size, dtype=np.int64)
    n = 0
    for t in range(a.size):
        if ma[a[t]] >= 0 and (mb.size == 0 or mb[b[t]] >= 0):
            out[n] = t
            n += 1
    return out[:n]


@njit(cache=True)
def _mapped(x, sel, m):
    out = np.empty(sel.size, dtype=np.int64)
    for t in range(sel.size):
        out[t] = m[x[sel[t]]] if m.size else x[sel[t]]
    return out


@njit(cache=True)
def _picked(x, sel):
    out = np.empty(sel.size, dtype=x.dtype)
    for t in range(sel.size):
        out[t] = x[sel[t]]
    return out


@njit(cache=True)
def _by_function(row, j, coef, ptr, qmap, n_fn):
    """A load table grouped by time function (CSR ``ptr``) on the kept rows (and columns j, if given)."""
    sel = _keep2(row, j, qmap, qmap if j.size else np.zeros(0, dtype=np.int64))
    new_ptr = np.zeros(n_fn + 1, dtype=np.int64)
    t = 0
    for f in range(n_fn):
        while t < sel.size and sel[t] < ptr[f + 1]:
            t += 1
        new_ptr[f + 1] = t
    return sel, new_ptr


@njit(cache=True)
def reduce_kernel_data(Pf, keep_q, qmap, cmap):
    """The kernel tuple P of an active set from the full set's by index selection (the same arrays, in the same
    order, as :class:`fncf_exu.system.assembly.ReducedArrays`: every term touching a dropped unknown vanishes)."""
    (M, k_r, k_c, k_v, d_r, d_c, d_v, cq_row, cq_j, cq_k, cq_coef, cl_row, cl_j, cl_coef, cl_fn,
     cc_row, cc_coef, cc_fn, ql_row, ql_j, ql_coef, ql_ptr, qc_row, qc_coef, qc_ptr) = Pf[:25]
    nq = keep_q.size
    Mr = np.empty((nq, nq))
    for a in range(nq):
        for b in range(nq):
            Mr[a, b] = M[keep_q[a], keep_q[b]]
    e = np.zeros(0, dtype=np.int64)
    sk = _keep2(k_r, k_c, qmap, qmap)
    sd = _keep2(d_r, d_c, qmap, qmap)
    sq = _keep2(cq_j, cq_k, qmap, qmap)
    sq2 = np.empty(sq.size, dtype=np.int64)
    n = 0
    for t in sq:
        if cmap[cq_row[t]] >= 0:
            sq2[n] = t
            n += 1
    sq = sq2[:n]
    sl = _keep2(cl_row, cl_j, cmap, qmap)
    sc = _keep2(cc_row, cc_row, cmap, e)
    n_fn = ql_ptr.size - 1
    sql, ql_ptr_r = _by_function(ql_row, ql_j, ql_coef, ql_ptr, qmap, n_fn)
    sqc, qc_ptr_r = _by_function(qc_row, e, qc_coef, qc_ptr, qmap, n_fn)
    return (Mr, _mapped(k_r, sk, qmap), _mapped(k_c, sk, qmap), _picked(k_v, sk),
            _mapped(d_r, sd, qmap), _mapped(d_c, sd, qmap), _picked(d_v, sd),
            _mapped(cq_row, sq, cmap), _mapped(cq_j, sq, qmap), _mapped(cq_k, sq, qmap), _picked(cq_coef, sq),
            _mapped(cl_row, sl, cmap), _mapped(cl_j, sl, qmap), _picked(cl_coef, sl), _mapped(cl_fn, sl, e),
            _mapped(cc_row, sc, cmap), _picked(cc_coef, sc), _mapped(cc_fn, sc, e),
            _mapped(ql_row, sql, qmap), _mapped(ql_j, sql, qmap), _picked(ql_coef, sql), ql_ptr_r,
            _mapped(qc_row, sqc, qmap), _picked(qc_coef, sqc), qc_ptr_r,
            *load_union(_mapped(ql_row, sql, qmap), _mapped(ql_j, sql, qmap), nq))


@njit(cache=True)
def load_union(ql_row, ql_j, nq):
    """(rows, columns, term → entry) of the distinct (row, column) entries of the loads linear in q, sorted by
    row then column: the kernel sums the active functions' coefficients once per step, not once per Newton
    iteration (the rotor's nodal patterns share one pattern: 4× fewer terms per iteration)."""
    stride = max(nq, 1)
    n = ql_row.size
    keys = np.empty(n, dtype=np.int64)
    for t in range(n):
        keys[t] = ql_row[t] * stride + ql_j[t]
    order = np.argsort(keys, kind="mergesort")
    term_entry = np.empty(n, dtype=np.int64)
    rows = np.empty(n, dtype=np.int64)
    cols = np.empty(n, dtype=np.int64)
    u = -1
    last = -1
    for o in range(n):
        t = order[o]
        if u < 0 or keys[t] != last:
            u += 1
            last = keys[t]
            rows[u], cols[u] = last // stride, last % stride
        term_entry[t] = u
    return rows[:u + 1].copy(), cols[:u + 1].copy(), term_entry


@njit(cache=True)
def set_inverse(G, S_old, S_new, T, G_full, from_template):
    """(T[S_new, S_new])⁻¹ from G = (T[S_old, S_old])⁻¹: the dropped unknowns D leave by the block-inverse
    identity T_KK⁻¹ = G_KK − G_KD G_DD⁻¹ G_DK, the started ones B enter by the Schur complement
    T_BB − T_BK T_KK⁻¹ T_KB; O(n²(|D| + |B|)) instead of a fresh O(n³) inverse, which is used where it is
    cheaper (large changes) or G is no template inverse (``from_template`` false); ``G_full`` (T⁻¹, or 0 × 0)
    serves the full set. Returns (inverse, how: 0 update, 1 fresh, 2 full)."""
    nT = T.shape[0]
    n_new = S_new.size
    if n_new == nT and G_full.shape[0] == nT:
        return G_full.copy(), 2
    pos_new = np.full(nT, -1, dtype=np.int64)
    for a in range(n_new):
        pos_new[S_new[a]] = a
    n_old = S_old.size
    kp = np.empty(n_old, dtype=np.int64)     # positions in S_old of the kept unknowns, then of the dropped
    dp = np.empty(n_old, dtype=np.int64)
    nK, nD = 0, 0
    in_old = np.zeros(nT, dtype=np.bool_)
    for a in range(n_old):
        in_old[S_old[a]] = True
        if pos_new[S_old[a]] >= 0:
            kp[nK] = a
            nK += 1
        else:
            dp[nD] = a
            nD += 1
    kp, dp = kp[:nK], dp[:nD]
    B = np.empty(n_new, dtype=np.int64)
    nB = 0
    for a in range(n_new):
        if not in_old[S_new[a]]:
            B[nB] = S_new[a]
            nB += 1
    B = B[:nB]
    cost_update = 2.0 * n_old * n_old * nD + FLOP_FRESH * nD ** 3 + 6.0 * nK * nK * nB + FLOP_FRESH * nB ** 3
    if not from_template or FLOP_FRESH * float(n_new) ** 3 <= cost_update:
        A = np.empty((n_new, n_new))
        for a in range(n_new):
            for b in range(n_new):
                A[a, b] = T[S_new[a], S_new[b]]
        return np.ascontiguousarray(np.linalg.inv(A)), 1
    GK = np.empty((nK, nK))
    for a in range(nK):
        for b in range(nK):
            GK[a, b] = G[kp[a], kp[b]]
    if nD:
        GKD = np.empty((nK, nD))
        GDK = np.empty((nD, nK))
        GDD = np.empty((nD, nD))
        for a in range(nK):
            for b in range(nD):
                GKD[a, b] = G[kp[a], dp[b]]
                GDK[b, a] = G[dp[b], kp[a]]
        for a in range(nD):
            for b in range(nD):
                GDD[a, b] = G[dp[a], dp[b]]
        GK -= GKD @ np.linalg.solve(GDD, GDK)
    out = np.empty((n_new, n_new))
    pk = np.empty(nK, dtype=np.int64)
    for a in range(nK):
        pk[a] = pos_new[S_old[kp[a]]]
    if nB == 0:
        for a in range(nK):
            for b in range(nK):
                out[pk[a], pk[b]] = GK[a, b]
        return out, 0
    JKB = np.empty((nK, nB))
    JBK = np.empty((nB, nK))
    JBB = np.empty((nB, nB))
    for a in range(nK):
        ka = S_old[kp[a]]
        for b in range(nB):
            JKB[a, b] = T[ka, B[b]]
            JBK[b, a] = T[B[b], ka]
    for a in range(nB):
        for b in range(nB):
            JBB[a, b] = T[B[a], B[b]]
    X = GK @ JKB
    Y = JBK @ GK
    Sinv = np.ascontiguousarray(np.linalg.inv(JBB - JBK @ X))
    XS = X @ Sinv
    top = GK + XS @ Y
    SY = Sinv @ Y
    pb = np.empty(nB, dtype=np.int64)
    for a in range(nB):
        pb[a] = pos_new[B[a]]
    _scatter_blocks(out, pk, pb, top, XS, SY, Sinv)
    return out, 0


@njit(cache=True)
def split_columns_compiled(Pc, nq, Ainv, A_ct, rot_c, rot_s, P, dense_fraction=0.25):
    """:func:`split_columns` with its Woodbury columns (:func:`woodbury_columns`), compiled: ``A_ct`` the
    template's C_q[:, ρ]ᵀ (2, nc), ``P`` the kernel data whose ρ terms the correction reads."""
    nr, ncol = Pc.shape
    pmax = 0.0
    for i in range(nr):
        for j in range(ncol):
            pmax = max(pmax, abs(Pc[i, j]))
    tol = 1e-15 * pmax
    nz = np.empty((nr, ncol), dtype=np.bool_)
    for i in range(nr):
        for j in range(ncol):
            nz[i, j] = abs(Pc[i, j]) > tol
    cols_l = np.empty(ncol, dtype=np.int64)
    nc_d = 0
    for j in range(ncol):
        cnt = 0
        for i in range(nr):
            if nz[i, j]:
                cnt += 1
        if cnt > dense_fraction * nr:
            cols_l[nc_d] = j
            nc_d += 1
    cols = cols_l[:nc_d]
    rows_l = np.empty(nr, dtype=np.int64)
    nr_d = 0
    for i in range(nr):
        cnt = 0
        for j in cols:
            if nz[i, j]:
                cnt += 1
        if cnt > dense_fraction * nc_d:
            rows_l[nr_d] = i
            nr_d += 1
    rows = rows_l[:nr_d]
    for i in rows:
        for j in cols:
            nz[i, j] = False
    ns = 0
    for i in range(nr):
        for j in range(ncol):
            if nz[i, j]:
                ns += 1
    s_row = np.empty(ns, dtype=np.int64)
    s_col = np.empty(ns, dtype=np.int64)
    s_val = np.empty(ns)
    t = 0
    n_sq = 0
    for i in range(nr):
        for j in range(ncol):
            if nz[i, j]:
                s_row[t], s_col[t], s_val[t] = i, j, Pc[i, j]
                if i < nq:
                    n_sq += 1
                t += 1
    Dt = np.empty((nc_d, nr_d))
    for a in range(nc_d):
        for b in range(nr_d):
            Dt[a, b] = Pc[rows[b], cols[a]]
    n_dq = 0
    for i in rows:
        if i < nq:
            n_dq += 1
    n = Ainv.shape[0]
    wc = np.empty((2, n))
    for i in range(n):
        wc[0, i] = Ainv[i, rot_c]
        wc[1, i] = Ainv[i, rot_s]
    nc = n - nq
    memo = np.full(4 * nc + 16, np.nan)
    rq, rl = rho_terms(P, rot_c, rot_s)
    return (Dt, rows, cols, n_dq, s_row, s_col, s_val, n_sq, wc, A_ct.copy(), memo, rq, rl)


@njit(cache=True)
def _set_data(active_mask, lay_f, Pf, nqf, ncf, group_f, pxf, pyf, rotf, bound_f, rec_idx, dwell_until, modal_loads,
              omega, mgf):
    """Everything :func:`integrate` takes that depends on the active set, built from the full set's arrays."""
    delta_f, gamma_f, rows_f, rho_f, frame_f = lay_f
    keep_q, keep_c, qmap, cmap, S = _set_unknowns(active_mask, delta_f, gamma_f, rows_f, nqf, ncf)
    nq = keep_q.size
    P = reduce_kernel_data(Pf, keep_q, qmap, cmap)
    group = np.empty(nq, dtype=np.int64)
    for a in range(nq):
        group[a] = group_f[keep_q[a]]
    pos = np.empty(nqf + ncf, dtype=np.int64)
    for i in range(nqf):
        pos[i] = qmap[i]
    for i in range(ncf):
        pos[nqf + i] = nq + cmap[i] if cmap[i] >= 0 else -1
    npx = 0
    for t in range(pxf.size):
        if pos[pxf[t]] >= 0:
            npx += 1
    px = np.empty(npx, dtype=np.int64)
    py = np.empty(npx, dtype=np.int64)
    n = 0
    for t in range(pxf.size):
        if pos[pxf[t]] >= 0:
            px[n], py[n] = pos[pxf[t]], pos[pyf[t]]
            n += 1
    ma = 0
    for k in range(active_mask.size):
        if active_mask[k]:
            ma += 1
    active = np.empty(ma, dtype=np.int64)
    delta_pos = np.empty(ma, dtype=np.int64)
    n = 0
    for k in range(active_mask.size):
        if active_mask[k]:
            active[n], delta_pos[n] = k, qmap[delta_f[k]]
            n += 1
    rho_pos = _mapped(rho_f, np.arange(rho_f.size), qmap)
    frame_pos = _mapped(frame_f, np.arange(frame_f.size), qmap)
    basis = (active, delta_pos, rho_pos, frame_pos, omega, dwell_until, modal_loads, mgf)
    b_pos, b_w, b_owner = bound_f
    sel = _keep2(b_pos, b_pos, qmap, np.zeros(0, dtype=np.int64))
    bound = (_mapped(b_pos, sel, qmap), _picked(b_w, sel), _picked(b_owner, sel))
    q_index, lam_index = rec_idx
    rq_pos = _mapped(q_index, np.arange(q_index.size), qmap)
    rl_pos = _mapped(lam_index, np.arange(lam_index.size), cmap)
    rot = np.array([qmap[rotf[0]], qmap[rotf[1]]], dtype=np.int64)
    return keep_q, keep_c, S, P, group, px, py, rot, basis, bound, rq_pos, rl_pos


@njit(cache=True)
def _set_projection(Ainv, A_T, S, nq, rot, P):
    """(Pc, q pairs, λ pairs, split) of the projection on an active set from its A⁻¹."""
    n = S.size
    nc = n - nq
    Pc = np.ascontiguousarray(Ainv[:, nq:])
    A_ct = np.empty((2, nc))
    for i in range(nc):
        A_ct[0, i] = A_T[S[nq + i], S[rot[0]]]
        A_ct[1, i] = A_T[S[nq + i], S[rot[1]]]
    split = split_columns_compiled(Pc, nq, Ainv, A_ct, rot[0], rot[1], P)
    return Pc, split


@njit(cache=True)
def _pairs(px, py, nq, q_level):
    n = 0
    for t in range(px.size):
        if (px[t] < nq) == q_level:
            n += 1
    ox = np.empty(n, dtype=np.int64)
    oy = np.empty(n, dtype=np.int64)
    n = 0
    shift = 0 if q_level else nq
    for t in range(px.size):
        if (px[t] < nq) == q_level:
            ox[n], oy[n] = px[t] - shift, py[t] - shift
            n += 1
    return ox, oy


SEEN_SETS = 32           # sets kept by integrate_variable (oldest replaced first)


@njit(cache=True)
def _mask_key(mask):
    """The active set as bits (−1: more than 62 modes, not kept)."""
    if mask.size > 62:
        return -1
    key = 0
    for k in range(mask.size):
        if mask[k]:
            key |= 1 << k
    return key


@njit(cache=True)
def _key_index(keys, key):
    for e in range(keys.size):
        if keys[e] == key:
            return e
    return -1


@njit(cache=True)
def _push_key(keys, n, key):
    """Append key to the first n of keys (dropping the oldest when full, as the list does); returns the count."""
    if n >= keys.size:
        for e in range(keys.size - 1):
            keys[e] = keys[e + 1]
        n -= 1
    keys[n] = key
    return n + 1


@njit(cache=True)
def integrate_variable(q, v, a, acc, lam, active_mask, Jinv, Ainv, jinv_template, Pf, F_table, t_table, ints, floats,
                       selection, rules, dwell_until, modal_loads, omega, mgf, lay_f, group_f, pxf, pyf, rotf,
                       bound_f, rec_f, J_T, G_full, A_T, GA_full, i0, i1, proj_f, events, counters):
    """:func:`integrate` with the variable basis deciding and applying its active-set changes here (SPEC §4;
    the rules of :class:`fncf_exu.solvers.basis.VariableBasis`, frame reuse only).

    A change carries the state like :func:`fncf_exu.system.main_system._change_active_set` (dropped modes leave
    exactly zero, started ones start at the rule's restart values with γ = δ ρ consistent) and the inverses by
    :func:`set_inverse` from the full-set templates J_T, A_T (G_full, GA_full: their inverses for the seed rule's
    all-modes steps, or 0 × 0). ``rules`` = [dwell periods, dwell time];
    ``lay_f`` = (δ (m), γ (m, r), mode rows (m, r), ρ, frame) of the basis body in full numbering; ``rec_f`` as
    ``rec`` of :func:`integrate` with the recorded full coordinates and rows in place of their positions;
    ``proj_f`` = (frame angle, F', F'', flags, Pc and split for no projection); ``events`` (cap, 5): (t, mode,
    modal energy, measured energy, threshold) of each drop, grown as needed; ``counters`` = [events,
    reactivations, changes, fresh inverses, updated inverses, compiled stretches, changes to a set met before (its
    data and inverses kept from then: no update)].
    Returns (status, i, iterations, norms, q, v, a, acc, lam, active_mask, Jinv, Ainv, jinv_template, events)."""
    nqf = group_f.size
    ncf = J_T.shape[0] - nqf
    Jinv, Ainv = np.ascontiguousarray(Jinv), np.ascontiguousarray(Ainv)      # one array type for the kept sets
    frame_p_arr, F1_table, F2_table, pflags, Pc0, split0 = proj_f
    project = pflags[0] != 0
    rec_delta, rec_delta_dot, rec_active, rec_residual, rec_energy, q_index, rec_q, rec_v, lam_index, rec_lam = rec_f
    m = omega.size
    r = lay_f[1].shape[1]
    delta_f, gamma_f, rho_f = lay_f[0], lay_f[1], lay_f[3]
    rule = int(selection[0])
    thr_abs, thr_rel, hysteresis = selection[1], selection[2], selection[4]
    keep_q, keep_c, S, P, group, px, py, rot, basis, bound, rq_pos, rl_pos = _set_data(
        active_mask, lay_f, Pf, nqf, ncf, group_f, pxf, pyf, rotf, bound_f, (q_index, lam_index), dwell_until,
        modal_loads, omega, mgf)
    nq = keep_q.size
    Pc, split = Pc0, split0
    if project:
        Pc, split = _set_projection(Ainv, A_T, S, nq, rot, P)
    qpx, qpy = _pairs(px, py, nq, True)
    cpx, cpy = _pairs(px, py, nq, False)
    step_ints = ints.copy()
    step_ints[0], step_ints[1] = rot[0], rot[1]
    iterations = 0
    refreshes = 0.0
    norms = np.zeros(4)
    f = np.empty(m)
    predicted = np.empty(m)
    z_work = np.empty(r * lay_f[4].size)
    # the sets met in this call, by their mask: a set the rule returns to takes its data and inverses from here
    # (a rule that toggles one mode meets few sets: ~4/5 of the changes on rotor-cyclic are returns)
    seen = _List()
    seen_keys = np.empty(SEEN_SETS, dtype=np.int64)      # their masks (_mask_key), oldest first
    n_seen = 0
    i = i0
    while i < i1:
        rec = (rec_delta, rec_delta_dot, rec_active, rec_residual, rec_energy, rq_pos, rec_q, rec_v, rl_pos, rec_lam)
        projection = (Pc, frame_p_arr, F1_table, F2_table, qpx, qpy, cpx, cpy, pflags, split)
        prev_in = selection[3]
        status, i_ret, its, norms, prev_out = integrate(q, v, a, acc, lam, P, F_table, t_table, Jinv, group, px, py,
                                                        step_ints, floats, selection, basis, bound, rec, i, i1,
                                                        projection)
        selection[3] = prev_out
        counters[5] += 1
        iterations += its
        refreshes += norms[3]
        norms[3] = refreshes
        i_end = i_ret + 1 if status == SELECT else i_ret
        for k in range(rq_pos.size):           # recorded coordinates of dropped modes are zero
            if rq_pos[k] < 0:
                for s in range(i, i_end):
                    rec_q[s, k] = 0.0
                    rec_v[s, k] = 0.0
        if status != SELECT:
            return (status, i_ret, iterations, norms, q, v, a, acc, lam, active_mask, Jinv, Ainv, jinv_template,
                    events)
        s_i = i_ret
        seg_start = i
        i = i_ret + 1
        step_ints[3] = 0
        # the rule (VariableBasis.select), on the converged step s_i
        active = basis[0]
        ma = active.size
        t = t_table[s_i]
        total = 0.0
        for k in range(ma):
            total += rec_energy[s_i, active[k]]
        thr = max(thr_abs, thr_rel * total)
        new_mask = active_mask.copy()
        restart_d = np.zeros(m)
        restart_v = np.zeros(m)
        n_drop = 0
        woke = False
        if events.shape[0] < counters[0] + ma:
            grown = np.empty((2 * events.shape[0] + ma, 5))
            grown[:counters[0]] = events[:counters[0]]
            events = grown
        if rule == 2:
            previous = prev_in
            if s_i > seg_start:
                previous = 0.0
                for k in range(ma):
                    previous += rec_energy[s_i - 1, active[k]]
            if total > previous:
                if ma < m:
                    counters[1] += 1
                    new_mask[:] = True
                    woke = True
            else:
                for k in range(ma):
                    e = rec_energy[s_i, active[k]]
                    if not e >= thr:
                        new_mask[active[k]] = False
                        ev = events[counters[0]]
                        ev[0], ev[1], ev[2], ev[3], ev[4] = t, active[k], e, e, thr
                        counters[0] += 1
                        n_drop += 1
        else:
            predicted_energy(q, a, basis[2], basis[3], mgf, modal_loads, s_i, omega, z_work, f, predicted)
            drop = thr / hysteresis
            for k in range(ma):
                mode = active[k]
                e = rec_energy[s_i, mode]
                p = predicted[mode]
                if not ((e >= drop and e > 0.0) or (p >= drop and p > 0.0) or t < dwell_until[mode]):
                    new_mask[mode] = False
                    ev = events[counters[0]]
                    ev[0], ev[1], ev[2], ev[3], ev[4] = t, mode, e, e, drop
                    counters[0] += 1
                    n_drop += 1
            for mode in range(m):
                if predicted[mode] > thr and not active_mask[mode]:
                    if not woke:
                        counters[1] += 1
                        woke = True
                    new_mask[mode] = True
                    dwell_until[mode] = t + max(rules[0] * 2 * np.pi / omega[mode], rules[1])
                    restart_d[mode] = f[mode] / (omega[mode] * omega[mode])
                    if s_i > 0:
                        rate = (modal_loads[s_i, mode] - modal_loads[s_i - 1, mode]) / (t - t_table[s_i - 1])
                        restart_v[mode] = rate / (omega[mode] * omega[mode])
        if n_drop == 0 and not woke:
            continue
        # carry the state to the new set
        counters[2] += 1
        qf, vf, af, accf = np.zeros(nqf), np.zeros(nqf), np.zeros(nqf), np.zeros(nqf)
        lamf = np.zeros(ncf)
        for k in range(nq):
            qf[keep_q[k]], vf[keep_q[k]], af[keep_q[k]], accf[keep_q[k]] = q[k], v[k], a[k], acc[k]
        for k in range(keep_c.size):
            lamf[keep_c[k]] = lam[k]
        for mode in range(m):
            if new_mask[mode] and not active_mask[mode]:
                dk, vk = restart_d[mode], restart_v[mode]
                qf[delta_f[mode]], vf[delta_f[mode]] = dk, vk
                for c in range(r):
                    g = gamma_f[mode, c]
                    rho, rho_d, rho_dd = qf[rho_f[c]], vf[rho_f[c]], af[rho_f[c]]
                    qf[g] = dk * rho
                    vf[g] = vk * rho + dk * rho_d
                    af[g] = 2 * (vk * rho_d) + dk * rho_dd
                    accf[g] = af[g]
        S_old = S
        old_key = _mask_key(active_mask)        # a set is kept when it is left (its inverses are template ones)
        if jinv_template and old_key >= 0 and _key_index(seen_keys[:n_seen], old_key) < 0:
            if len(seen) >= SEEN_SETS:
                seen.pop(0)
            seen.append((keep_q, keep_c, S, P, group, px, py, rot, basis, bound, rq_pos, rl_pos, Jinv, Ainv, Pc,
                         split, qpx, qpy, cpx, cpy))
            n_seen = _push_key(seen_keys, n_seen, old_key)
        active_mask = new_mask
        key = _mask_key(active_mask)
        hit = _key_index(seen_keys[:n_seen], key) if key >= 0 else -1
        if hit >= 0:
            (keep_q, keep_c, S, P, group, px, py, rot, basis, bound, rq_pos, rl_pos, Jinv, Ainv, Pc, split,
             qpx, qpy, cpx, cpy) = seen[hit]
            counters[6] += 1
        else:
            keep_q, keep_c, S, P, group, px, py, rot, basis, bound, rq_pos, rl_pos = _set_data(
                active_mask, lay_f, Pf, nqf, ncf, group_f, pxf, pyf, rotf, bound_f, (q_index, lam_index),
                dwell_until, modal_loads, omega, mgf)
            Jinv, how = set_inverse(Jinv, S_old, S, J_T, G_full, jinv_template)
            counters[3 if how == 1 else 4] += 1
            if project:
                Ainv = set_inverse(Ainv, S_old, S, A_T, GA_full, True)[0]
                Pc, split = _set_projection(Ainv, A_T, S, keep_q.size, rot, P)
            qpx, qpy = _pairs(px, py, keep_q.size, True)
            cpx, cpy = _pairs(px, py, keep_q.size, False)
        jinv_template = True
        nq = keep_q.size
        q, v, a, acc = np.empty(nq), np.empty(nq), np.empty(nq), np.empty(nq)
        for k in range(nq):
            q[k], v[k], a[k], acc[k] = qf[keep_q[k]], vf[keep_q[k]], af[keep_q[k]], accf[keep_q[k]]
        lam = np.empty(keep_c.size)
        for k in range(keep_c.size):
            lam[k] = lamf[keep_c[k]]
        step_ints[0], step_ints[1] = rot[0], rot[1]
    return DONE, i1, iterations, norms, q, v, a, acc, lam, active_mask, Jinv, Ainv, jinv_template, events


def warm_up():
    """Compile (or load from the on-disk cache) outside any timed loop: a 1-coordinate spring."""
    f64, i64 = np.zeros(0), np.zeros(0, dtype=np.int64)
    one_i, one_f = np.zeros(1, dtype=np.int64), np.ones(1)
    P = (np.eye(1), one_i, one_i, one_f, i64, i64, f64, i64, i64, i64, f64, i64, i64, f64, i64, i64, f64, i64,
         i64, i64, f64, np.zeros(2, dtype=np.int64), i64, f64, np.zeros(2, dtype=np.int64), i64, i64, i64)
    n = 2
    x = [np.zeros(1) for _ in range(5)]
    ints = np.array([-1, -1, 2, 1], dtype=np.int64)
    floats = np.array([1e-3, 1.0, 0.25, 1.0, 0.5, 0.0, 1e-10, 1e-15, 0.3, 2000.0, 1e-12, 0.0, 0.5])
    m = 1
    basis = (np.zeros(m, dtype=np.int64), i64, i64, i64, np.ones(m), np.zeros(m), np.zeros((1, m)), np.zeros((0, 0)))
    bound = (i64, f64, i64)
    rec = (np.zeros((n, m)), np.zeros((n, m)), np.zeros((n, m), dtype=np.bool_), np.zeros(n), np.zeros((n, m)),
           i64, np.zeros((n, 0)), np.zeros((n, 0)), i64, np.zeros((n, 0)))
    projection = (np.zeros((1, 0)), np.zeros(1), np.zeros((n, 1)), np.zeros((n, 1)), i64, i64, i64, i64,
                  np.array([1, 2, 1], dtype=np.int64), split_columns(np.zeros((1, 0)), 1))
    integrate(x[0], x[1], x[2], x[3], np.zeros(0), P, np.ones((n, 1)), np.arange(1, n + 1) * 1e-3, np.eye(1),
              np.zeros(1, dtype=np.int64), i64, i64, ints, floats, np.array([0.0, 0.0, 0.1, np.inf, 1.0, 1e-8]),
              basis, bound, rec, 0, 1, projection)
    newton_step(np.zeros(1), np.zeros(0), np.zeros(1), np.zeros(1), np.zeros(1), np.ones(1), P, np.eye(1),
                np.zeros(1, dtype=np.int64), i64, i64, ints, floats[:11], active_functions(np.ones(1)),
                work_arrays(1, 0, 0, P[11].size))
    constraint_max(np.zeros(1), np.ones(1), P, 0)


# ---- one step of integrate with its arguments held natively (system/stepper.py's one-step path) ------------------
# A co-simulation steps one step per call: unboxing integrate's ~80 argument arrays costs more than the step. A
# StructRef holds them (built once per active set and iteration matrix); integrate_held unboxes one object. Here,
# next to integrate: numba's cache of a kernel does not notice changes in another module's kernels it calls.
from numba.core.extending import overload as _overload  # noqa: E402
from numba.experimental import structref as _structref  # noqa: E402

_HELD_FIELDS = ("P", "F_table", "t_table", "Jinv", "group", "px", "py", "ints", "floats", "selection", "basis",
                "bound", "rec", "projection")


@_structref.register
class HeldArgumentsType(_types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, _types.unliteral(typ)) for name, typ in fields)


class HeldArguments(_structref.StructRefProxy):
    """integrate's arguments but the state and the steps (the arrays are shared, not copied)."""


_structref.define_boxing(HeldArgumentsType, HeldArguments)


def _new_held(P, F_table, t_table, Jinv, group, px, py, ints, floats, selection, basis, bound, rec, projection):
    raise NotImplementedError


@_overload(_new_held)
def _new_held_impl(P, F_table, t_table, Jinv, group, px, py, ints, floats, selection, basis, bound, rec, projection):
    held_type = HeldArgumentsType(fields=list(zip(_HELD_FIELDS, (P, F_table, t_table, Jinv, group, px, py, ints,
                                                                 floats, selection, basis, bound, rec, projection))))

    def impl(P, F_table, t_table, Jinv, group, px, py, ints, floats, selection, basis, bound, rec, projection):
        st = _structref.new(held_type)
        st.P, st.F_table, st.t_table, st.Jinv, st.group, st.px, st.py = P, F_table, t_table, Jinv, group, px, py
        st.ints, st.floats, st.selection, st.basis, st.bound, st.rec = ints, floats, selection, basis, bound, rec
        st.projection = projection
        return st
    return impl


@njit(cache=True)
def held_arguments(P, F_table, t_table, Jinv, group, px, py, ints, floats, selection, basis, bound, rec, projection):
    """The HeldArguments of :func:`integrate_held`."""
    return _new_held(P, F_table, t_table, Jinv, group, px, py, ints, floats, selection, basis, bound, rec,
                     projection)


@njit(cache=True)
def integrate_held(held, q, v, a, acc, lam, i0, i1):
    """:func:`integrate` (steps i0..i1-1) with the arguments of ``held``."""
    return integrate(q, v, a, acc, lam, held.P, held.F_table, held.t_table, held.Jinv, held.group, held.px, held.py,
                     held.ints, held.floats, held.selection, held.basis, held.bound, held.rec, i0, i1,
                     held.projection)


def warm_up_held():
    """:func:`warm_up`'s 1-coordinate spring through held_arguments and integrate_held (load them from the cache
    outside any timed loop)."""
    f64, i64 = np.zeros(0), np.zeros(0, dtype=np.int64)
    one_i, one_f = np.zeros(1, dtype=np.int64), np.ones(1)
    P = (np.eye(1), one_i, one_i, one_f, i64, i64, f64, i64, i64, i64, f64, i64, i64, f64, i64, i64, f64, i64,
         i64, i64, f64, np.zeros(2, dtype=np.int64), i64, f64, np.zeros(2, dtype=np.int64), i64, i64, i64)
    n, m = 2, 1
    x = [np.zeros(1) for _ in range(4)]
    ints = np.array([-1, -1, 2, 1, 0], dtype=np.int64)
    floats = np.array([1e-3, 1.0, 0.25, 1.0, 0.5, 0.0, 1e-10, 1e-15, 0.3, 2000.0, 1e-12, 0.0, 0.5])
    basis = (np.zeros(m, dtype=np.int64), i64, i64, i64, np.ones(m), np.zeros(m), np.zeros((1, m)), np.zeros((0, 0)))
    rec = (np.zeros((n, m)), np.zeros((n, m)), np.zeros((n, m), dtype=np.bool_), np.zeros(n), np.zeros((n, m)),
           i64, np.zeros((n, 0)), np.zeros((n, 0)), i64, np.zeros((n, 0)))
    projection = (np.zeros((1, 0)), np.zeros(1), np.zeros((n, 1)), np.zeros((n, 1)), i64, i64, i64, i64,
                  np.array([1, 2, 1], dtype=np.int64), split_columns(np.zeros((1, 0)), 1))
    held = held_arguments(P, np.ones((n, 1)), np.arange(1, n + 1) * 1e-3, np.eye(1), np.zeros(1, dtype=np.int64),
                          i64, i64, ints, floats, np.array([0.0, 0.0, 0.1, np.inf, 1.0, 1e-8]), basis,
                          (i64, f64, i64), rec, projection)
    integrate_held(held, x[0], x[1], x[2], x[3], np.zeros(0), 0, 1)
