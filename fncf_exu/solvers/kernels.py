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

CONVERGED, REFRESH, NOT_CONVERGED, NOT_FINITE, CONSTRAINTS_VIOLATED, TOO_LARGE = 0, 1, 2, 3, 4, 5
DONE, SELECT = 10, 11
# without frame reuse a refresh (Schur complement, :func:`schur_inverse`) costs a few iterations: refresh a
# stale matrix already at this contraction, below newton.modifiedNewtonContractivity (7.6 → 5.5 iterations per
# step on pendulum-flexible)
STALE_REFRESH_CONTRACTION = 0.1
# the refined projection without frame reuse rebuilds its inverse once a sweep contracts less than this
PROJECTION_REBUILD_CONTRACTION = 0.5


@njit(cache=True)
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


@njit(cache=True)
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


@njit(cache=True)
def _velocity_rows(q, v, F, F1, P, out):
    """out = C_q(q) v + ∂c/∂t: the velocity-level constraints."""
    cq_row, cq_j, cq_k, cq_coef = P[7], P[8], P[9], P[10]
    cl_row, cl_j, cl_coef, cl_fn = P[11], P[12], P[13], P[14]
    cc_row, cc_coef, cc_fn = P[15], P[16], P[17]
    out[:] = 0.0
    for t in range(cq_row.size):
        j, k = cq_j[t], cq_k[t]
        out[cq_row[t]] += cq_coef[t] * (q[j] * v[k] + q[k] * v[j])
    for t in range(cl_row.size):
        j, f = cl_j[t], cl_fn[t]
        out[cl_row[t]] += cl_coef[t] * (F[f] * v[j] + F1[f] * q[j])
    for t in range(cc_row.size):
        out[cc_row[t]] += cc_coef[t] * F1[cc_fn[t]]


@njit(cache=True)
def _acceleration_rows(q, v, a, F, F1, F2, P, out):
    """out = c̈ = C_q q̈ + q̇ᵀH q̇ + 2 ∂C_q/∂t q̇ + ∂²c/∂t²: the acceleration-level constraints."""
    cq_row, cq_j, cq_k, cq_coef = P[7], P[8], P[9], P[10]
    cl_row, cl_j, cl_coef, cl_fn = P[11], P[12], P[13], P[14]
    cc_row, cc_coef, cc_fn = P[15], P[16], P[17]
    out[:] = 0.0
    for t in range(cq_row.size):
        j, k = cq_j[t], cq_k[t]
        out[cq_row[t]] += cq_coef[t] * (q[j] * a[k] + q[k] * a[j] + 2.0 * v[j] * v[k])
    for t in range(cl_row.size):
        j, f = cl_j[t], cl_fn[t]
        out[cl_row[t]] += cl_coef[t] * (F[f] * a[j] + 2.0 * F1[f] * v[j] + F2[f] * q[j])
    for t in range(cc_row.size):
        out[cc_row[t]] += cc_coef[t] * F2[cc_fn[t]]


@njit(cache=True)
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
        woodbury = (np.zeros((0, Pc.shape[0])), np.zeros((0, Pc.shape[1])), np.zeros(0))
    return (np.ascontiguousarray(Pc[np.ix_(rows, cols)].T), rows.astype(np.int64), cols.astype(np.int64),
            int(np.sum(rows < nq)), s_row.astype(np.int64), s_col.astype(np.int64),
            np.ascontiguousarray(Pc[s_row, s_col]), int(np.sum(s_row < nq))) + tuple(woodbury)


def woodbury_columns(inverse, A, nq, rot_c, rot_s, n_functions):
    """(A⁻¹[:, ρ]ᵀ, C_q[:, ρ]ᵀ of the template, memo) for the rank-4 correction of :func:`_project_level`:
    rotated back to the template's frame, C_q differs from the template's only in its two ρ columns."""
    nc = A.shape[0] - nq
    return (np.ascontiguousarray(inverse[:, [rot_c, rot_s]].T), np.ascontiguousarray(A[nq:, [rot_c, rot_s]].T),
            np.full(nq + n_functions + 4 * nc + 16, np.nan))


@njit(cache=True)
def projection_constants(P, nq, enabled):
    """(state, M_RR⁻¹, R, Z) for :func:`projection_inverse`: Z the coordinates without mass (rows and columns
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
    for a in range(nr):
        for b in range(nr):
            Ainv[R[a], R[b]] = top[a, b]
        for b in range(m):
            Ainv[R[a], pos[b]] = -WS[a, b]
            Ainv[pos[b], R[a]] = -WS[a, b]
    for a in range(m):
        for b in range(m):
            Ainv[pos[a], pos[b]] = Sinv[a, b]


@njit(cache=True)
def _apply_columns(split, g, d, gd, q_only):
    """d = Pc g (rows < nq only if ``q_only``) with the split of :func:`split_columns`; ``gd``: work."""
    Dt, d_rows, d_cols, n_dq, s_row, s_col, s_val, n_sq = split[:8]
    nd = n_dq if q_only else d_rows.size
    ns = n_sq if q_only else s_row.size
    d[:] = 0.0
    y = gd[:nd]
    y[:] = 0.0
    for j in range(d_cols.size):           # axpy on contiguous rows of Dᵀ: vectorised, no BLAS call overhead
        gj = g[d_cols[j]]
        if gj != 0.0:
            row = Dt[j]
            for i in range(nd):
                y[i] += row[i] * gj
    for i in range(nd):
        d[d_rows[i]] = y[i]
    for t in range(ns):
        d[s_row[t]] += s_val[t] * g[s_col[t]]


@njit(cache=True)
def _lam_block(split, g, out, gd, nq):
    """out[k] = Pc[nq:] g[k], k = 0, 1 (the multiplier rows) with the split of :func:`split_columns`, in one
    pass; ``gd``: work."""
    Dt, d_rows, d_cols, n_dq, s_row, s_col, s_val, n_sq = split[:8]
    nd = d_rows.size - n_dq
    y0 = gd[:nd]
    y1 = gd[nd:2 * nd]
    y0[:] = 0.0
    y1[:] = 0.0
    for j in range(d_cols.size):
        g0, g1 = g[0, d_cols[j]], g[1, d_cols[j]]
        row = Dt[j, n_dq:]
        for i in range(nd):
            y0[i] += row[i] * g0
            y1[i] += row[i] * g1
    out[:, :] = 0.0
    for i in range(nd):
        out[0, d_rows[n_dq + i] - nq] = y0[i]
        out[1, d_rows[n_dq + i] - nq] = y1[i]
    for t in range(n_sq, s_row.size):
        out[0, s_row[t] - nq] += s_val[t] * g[0, s_col[t]]
        out[1, s_row[t] - nq] += s_val[t] * g[1, s_col[t]]


@njit(cache=True)
def _invert_small(K):
    """K⁻¹ in place (Gauss-Jordan, partial pivoting): a 4×4 without a LAPACK call."""
    n = K.shape[0]
    W = np.zeros((n, 2 * n))
    W[:, :n] = K
    for i in range(n):
        W[i, n + i] = 1.0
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
    K[:, :] = W[:, n:]


@njit(cache=True)
def _woodbury_weights(q, F, P, split, phi, rot_c, rot_s, cpx, cpy, g, gd):
    """The rank-4 correction of the template's inverse, in the template's frame: with ΔA = U Vᵀ,
    U = [e_ρ, w], V = [w, e_ρ], w = [0; ΔC_ρ] (ΔC_ρ: the ρ columns of R_cᵀ C_q(q) R_q − C_q(template)),
    A⁻¹ b = A_t⁻¹ b − A_t⁻¹ U y, y = (I + Vᵀ A_t⁻¹ U)⁻¹ Vᵀ A_t⁻¹ b, b = [0; −g]: g becomes g + ΔC_ρ y_w
    in place and A_t⁻¹[:, ρ] y_ρ (returned y[:2]) adds to the applied columns. The 4×4 system depends on
    (q, F) only: memoised on them (the acceleration level reuses the velocity level's)."""
    col, ct, memo = split[8], split[9], split[10]
    nq = q.size
    nc = g.size
    cq_row, cq_j, cq_k, cq_coef = P[7], P[8], P[9], P[10]
    cl_row, cl_j, cl_coef, cl_fn = P[11], P[12], P[13], P[14]
    nk = memo.size - 4 * nc - 16              # memo = [q, F | ΔC_ρ | Pc[nq:] ΔC_ρ | (I + Vᵀ A_t⁻¹ U)⁻¹]
    same = nk == nq + F.size
    if same:
        for i in range(nq):
            if memo[i] != q[i]:
                same = False
                break
    if same:
        for i in range(F.size):
            if memo[nq + i] != F[i]:
                same = False
                break
    dC = memo[nk:nk + 2 * nc].reshape((2, nc))
    h = memo[nk + 2 * nc:nk + 4 * nc].reshape((2, nc))
    K = memo[nk + 4 * nc:].reshape((4, 4))
    if not same:
        if nk == nq + F.size:
            memo[:nq] = q
            memo[nq:nk] = F
        C = np.zeros((2, nc))         # C_q(q)[:, ρ]ᵀ, then in the template's frame: R_cᵀ C_q R_q (ρ is one pair)
        for t in range(cq_row.size):
            r, j, k, cf = cq_row[t], cq_j[t], cq_k[t], cq_coef[t]
            if j == rot_c:
                C[0, r] += cf * q[k]
            elif j == rot_s:
                C[1, r] += cf * q[k]
            if k == rot_c:
                C[0, r] += cf * q[j]
            elif k == rot_s:
                C[1, r] += cf * q[j]
        for t in range(cl_row.size):
            if cl_j[t] == rot_c:
                C[0, cl_row[t]] += cl_coef[t] * F[cl_fn[t]]
            elif cl_j[t] == rot_s:
                C[1, cl_row[t]] += cl_coef[t] * F[cl_fn[t]]
        c, s = np.cos(phi), np.sin(phi)
        for i in range(nc):
            dC[0, i] = c * C[0, i] + s * C[1, i]
            dC[1, i] = c * C[1, i] - s * C[0, i]
        if phi != 0.0:
            _rotate(dC[0], cpx, cpy, -phi)
            _rotate(dC[1], cpx, cpy, -phi)
        for i in range(nc):
            dC[0, i] -= ct[0, i]
            dC[1, i] -= ct[1, i]
        _lam_block(split, dC, h, gd, nq)
        for a in range(2):
            for b in range(2):
                ww, we, ew = 0.0, 0.0, 0.0
                for i in range(nc):
                    ww += dC[a, i] * h[b, i]
                    we += dC[a, i] * col[b, nq + i]
                    ew += col[a, nq + i] * dC[b, i]
                rho_a = rot_c if a == 0 else rot_s
                K[a, b] = we + (1.0 if a == b else 0.0)        # w_aᵀ A⁻¹ e_b
                K[a, 2 + b] = ww                                # w_aᵀ A⁻¹ w_b
                K[2 + a, b] = col[b, rho_a]                     # e_aᵀ A⁻¹ e_b
                K[2 + a, 2 + b] = ew + (1.0 if a == b else 0.0)  # e_aᵀ A⁻¹ w_b
        _invert_small(K)                # kept inverted: applied twice per step
    s = np.empty(4)
    for a in range(2):
        hw, cw = 0.0, 0.0
        for i in range(nc):
            hw += h[a, i] * g[i]
            cw += col[a, nq + i] * g[i]
        s[a] = -hw
        s[2 + a] = -cw
    y = np.zeros(4)
    for a in range(4):
        for b in range(4):
            y[a] += K[a, b] * s[b]
    for i in range(nc):
        g[i] += y[2] * dC[0, i] + y[3] * dC[1, i]
    return y


@njit(cache=True)
def _correct(x, lam, acc, d, nq, nc, g_of, c_acc, with_lam, phi, qpx, qpy, cpx, cpy):
    """Rotate the solve d back into the current frame and subtract it: x, and at the acceleration level acc
    (acc follows q̈) and λ."""
    if phi != 0.0:
        _rotate(d[:nq], qpx, qpy, phi)
        if g_of == 1:
            _rotate(d[nq:], cpx, cpy, phi)
    for i in range(nq):
        x[i] -= d[i]
    if g_of == 1:
        for i in range(nq):
            acc[i] -= c_acc * d[i]
        if with_lam:
            for i in range(nc):
                lam[i] -= d[nq + i]


@njit(cache=True)
def _project_level(x, lam, g_of, q, v, a, F, F1, F2, P, split, frame_p, rot_c, rot_s, qpx, qpy, cpx, cpy, sweeps,
                   with_lam, acc, c_acc, g, d):
    """One mass-orthogonal projection: x += Δx with [[M, C_qᵀ], [C_q, 0]] [Δx; μ] = [0; −g(x)], g the
    velocity (g_of 0) or acceleration (g_of 1) constraints; at the acceleration level μ corrects λ and acc
    follows q̈. ``split``: the cached Pc of :func:`split_columns`. Returns the last |g|∞ and whether the sweeps
    stagnated (a stale Pc). With the ρ columns of ``split`` (:func:`woodbury_columns`) one exact solve:
    the template's inverse plus the rank-4 (Woodbury) correction of the ρ columns of C_q, no sweeps."""
    nq, nc = x.size, g.size
    phi = np.arctan2(q[rot_s], q[rot_c]) - frame_p if rot_c >= 0 else 0.0
    rows = nq + nc if g_of == 1 else nq
    gd = np.empty(nq + nc)
    prev = np.inf
    gmax, xmax = _level_rows(g_of, q, v, x, F, F1, F2, P, g)
    col = split[8]
    if col.shape[0] == 2 and rot_c >= 0:
        if gmax <= 1e-15 * xmax:
            return gmax, False
        if phi != 0.0:
            _rotate(g, cpx, cpy, -phi)
        y = _woodbury_weights(q, F, P, split, phi, rot_c, rot_s, cpx, cpy, g, gd)
        _apply_columns(split, g, d[:rows], gd, g_of == 0)
        for i in range(rows):
            d[i] += y[0] * col[0, i] + y[1] * col[1, i]
        _correct(x, lam, acc, d, nq, nc, g_of, c_acc, with_lam, phi, qpx, qpy, cpx, cpy)
        return gmax, False
    for sweep in range(1 + sweeps):
        if sweep > 0:                       # |x|∞ moves by the (tiny) corrections only: keep the first
            gmax = _level_rows(g_of, q, v, x, F, F1, F2, P, g)[0]
        if gmax <= 1e-15 * xmax:            # round-off: projected
            return gmax, False
        if sweep > 0 and gmax > 0.5 * prev:
            return gmax, gmax > 1e-9 * xmax
        if sweep > 0 and gmax * (gmax / prev) <= 1e-16 * xmax:
            sweeps = sweep                  # the measured contraction puts the next g far below round-off
        prev = gmax
        if phi != 0.0:
            _rotate(g, cpx, cpy, -phi)
        _apply_columns(split, g, d[:rows], gd, g_of == 0)
        _correct(x, lam, acc, d, nq, nc, g_of, c_acc, with_lam, phi, qpx, qpy, cpx, cpy)
        if sweep == sweeps:
            break
    return gmax, False


@njit(cache=True)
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
def _rotate(x, px, py, phi):
    c, s = np.cos(phi), np.sin(phi)
    for i in range(px.size):
        xa, ya = x[px[i]], x[py[i]]
        x[px[i]] = c * xa - s * ya
        x[py[i]] = s * xa + c * ya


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
def work_arrays(nq, nc, n_lin):
    """Work arrays of :func:`newton_step`; ``n_lin``: entries of the loads linear in q (P[25].size)."""
    n = nq + nc
    return (np.empty(n), np.empty(nq), np.empty(nq), np.empty(n), np.empty(nq), np.empty(nc), np.zeros(4),
            np.empty((nq, nq)), np.zeros(1), np.empty(n_lin))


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
        T = np.eye(s) + E @ rows[:, idx]
        X = np.linalg.solve(T, E @ rows)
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
def newton_step(a, lam, q_base, v_base, acc_base, F, P, Jinv, group, px, py, ints, floats, active_fns, work):
    """Modified Newton on (q̈, λ) from the guess (a, lam), in place. Returns (status, iterations, norms).

    ints = [rot_c, rot_s (positions of cos/sin of the rotating frame, -1: no frame reuse), max_iter, fresh]
    floats = [h, c_acc, β, β', γ, frame angle of Jinv, rtol, atol, contractivity, γ' = γ/(βh), constraint
    tolerance of convergence (|c|∞ before the last increment)]
    group: 0 for frame coordinates, 1 for flexible ones (convergence is judged per group).
    Without frame reuse a stale ``Jinv`` is rebuilt here, in place, at the current iterate (norms[3] counts
    the rebuilds); with it, REFRESH hands that to the caller, which keeps the frame-rotation cache.
    ``active_fns``: :func:`active_functions` of F; ``work``: (rhs, q, v, dx, res, c, norms, A0⁻¹, its state, the
    linear loads' entries) of :func:`work_arrays`, reused across steps.
    """
    rot_c, rot_s, max_iter, fresh = ints[0], ints[1], ints[2], ints[3] != 0
    h, c_acc, bt, beta_p, gm, frame0 = floats[0], floats[1], floats[2], floats[3], floats[4], floats[5]
    rtol, atol, contractivity, gamma_p, ctol = floats[6], floats[7], floats[8], floats[9], floats[10]
    nq = a.size
    nc = lam.size
    n = nq + nc
    rhs, q, v, dx, res, c, norms, A0inv, a0_state, lin = work
    (M, k_r, k_c, k_v, d_r, d_c, d_v, cq_row, cq_j, cq_k, cq_coef, cl_row, cl_j, cl_coef, cl_fn,
     cc_row, cc_coef, cc_fn, ql_row, ql_j, ql_coef, ql_ptr, qc_row, qc_coef, qc_ptr) = P[:25]
    lu_row, lu_j = P[25], P[26]      # the loads linear in q, per distinct entry: lin (once per step)
    _linear_loads(F, active_fns, P, lin)
    err_prev = np.inf
    norms[:] = 0.0
    for it in range(1, max_iter + 1):
        for i in range(nq):
            acc = acc_base[i] + c_acc * a[i]
            q[i] = q_base[i] + h * h * bt * acc
            v[i] = v_base[i] + h * gm * acc
        # rhs = −(M a + D v + K q + C_qᵀ λ − Q) and −β' c(q): written here, not called (a call passes ~35
        # arrays, each reference-counted: 15 % of a step on a 7-mode set)
        np.dot(M, a, res)          # into the work array: no temporary per iteration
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
            cf = cl_coef[t] * F[cl_fn[t]]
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
                return NOT_FINITE, it, norms
            if i < nq and abs(rhs[i]) > rmax:
                rmax = abs(rhs[i])
        gmax = 0.0
        for i in range(nq, n):
            gmax = max(gmax, abs(rhs[i]) / beta_p)
        phi = 0.0
        if rot_c >= 0:
            phi = np.arctan2(q[rot_s], q[rot_c]) - frame0
            _rotate(rhs, px, py, -phi)
        np.dot(Jinv, rhs, dx)      # into the work array
        if rot_c >= 0:
            _rotate(dx, px, py, phi)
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
            return NOT_FINITE, it, norms
        # increments and constraints (small increments alone let c drift); a stale matrix without frame reuse
        # must show its contraction once (a second iteration) before one increment counts as convergence
        if err <= 1.0 and gmax <= ctol and (it > 1 or fresh or rot_c >= 0):
            return CONVERGED, it, norms
        contraction = err / err_prev
        err_prev = err
        if (contraction > contractivity or (rot_c < 0 and contraction > STALE_REFRESH_CONTRACTION)) and not fresh:
            if rot_c >= 0:
                return REFRESH, it, norms
            for i in range(nq):        # the iterate's q, λ: rebuild the matrix there
                q[i] = q_base[i] + h * h * bt * (acc_base[i] + c_acc * a[i])
            if a0_state[0] == 0.0:
                _constant_block_inverse(P, beta_p, gamma_p, A0inv, a0_state)
            if not (a0_state[0] > 0.0 and schur_inverse(q, lam, F, active_fns, P, beta_p, A0inv, Jinv)):
                J = np.empty((n, n))
                iteration_matrix(q, lam, F, active_fns, P, beta_p, gamma_p, J)
                Jinv[:, :] = np.linalg.inv(J)
            norms[3] += 1.0
            fresh = True
            err_prev = np.inf
    return NOT_CONVERGED, max_iter, norms


@njit(cache=True)
def integrate(q, v, a, acc, lam, P, F_table, t_table, Jinv, group, px, py, ints, floats, selection, basis, bound,
              rec, i0, i1, projection):
    """Steps i0..i1-1 of a run on tabulated time functions, recording as it goes.

    Returns (status, i, iterations, norms, previous_total): DONE after step i1-1; SELECT after step i
    when the basis may change its active set (the Python basis decides); REFRESH / NOT_CONVERGED /
    NOT_FINITE before step i, with the state left at step i-1.
    ints, floats: as :func:`newton_step`, floats extended by [α_m, α_f].
    selection = [rule (0 none, 1 predictive, 2 seed), threshold_abs, threshold_rel, previous total energy,
    hysteresis (predictive: drop below threshold / hysteresis), constraint tolerance]; a converged step
    whose constraints exceed the tolerance (CONSTRAINTS_VIOLATED) or whose deflection bound Σ|δ_k| max|φ_k|
    of a body exceeds its limit (TOO_LARGE) stops the run, step i not kept.
    basis = (active modes, δ positions, ρ positions, frame positions, ω, dwell_until, modal patterns
    (n_fn, m), M_γ,frame) of the body whose basis may change; bound = (δ positions, max|φ|/limit, body);
    rec = (δ, δ̇, active, residual, energy, q positions, q record, v record, λ positions, λ record).
    projection = (Pc = [[M, C_qᵀ], [C_q, 0]]⁻¹[:, nq:], its frame angle, F' table, F'' table, q pairs, λ pairs,
    [project, sweeps, project λ]): after each converged step q̇ and (q̈, λ) are projected onto the velocity and
    acceleration constraints (SPEC §10; without frame reuse a stale Pc is rebuilt here).
    """
    Pc, frame_p_arr, F1_table, F2_table, qpx, qpy, cpx, cpy, pflags, split = projection
    project, sweeps, with_lam = pflags[0] != 0, pflags[1], pflags[2] != 0
    active, delta_pos, rho_pos, frame_pos, omega, dwell_until, modal_patterns, mass_gamma_frame = basis
    bound_pos, bound_w, bound_body = bound
    rec_delta, rec_delta_dot, rec_active, rec_residual, rec_energy, rq_pos, rec_q, rv_rec, rl_pos, rec_lam = rec
    h, c_acc, bt, gm = floats[0], floats[1], floats[2], floats[4]
    am, af = floats[11], floats[12]
    nq, m = q.size, omega.size
    nc = lam.size
    ma = delta_pos.size
    r = rho_pos.size
    rule = int(selection[0])
    thr_abs, thr_rel, previous_total, hysteresis = selection[1], selection[2], selection[3], selection[4]
    step_floats = floats[:11].copy()
    step_ints = ints.copy()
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
    work = work_arrays(nq, nc, P[25].size)
    fn_work = np.empty(F_table.shape[1], dtype=np.int64)
    c_work = np.empty(nc)
    g_work = np.empty(nc)
    d_work = np.empty(nq + nc)
    d2_work = np.empty(nq + nc)
    w_work = np.empty(2 * nq + nc)
    A_work = np.empty((nq + nc, nq + nc)) if (project and ints[0] < 0) else np.empty((0, 0))
    pconst = projection_constants(P, nq, project and ints[0] < 0)
    n_load = 0
    load_fns = np.empty(modal_patterns.shape[0], dtype=np.int64)   # columns that load the basis body's modes
    for j in range(modal_patterns.shape[0]):
        for mode in range(modal_patterns.shape[1]):
            if modal_patterns[j, mode] != 0.0:
                load_fns[n_load] = j
                n_load += 1
                break
    load_fns = load_fns[:n_load]
    for i in range(i0, i1):
        for k in range(nq):
            q_base[k] = q[k] + h * v[k] + h * h * (0.5 - bt) * acc[k]
            v_base[k] = v[k] + h * (1 - gm) * acc[k]
            acc_base[k] = (af * a[k] - am * acc[k]) / (1 - am)
            a_new[k] = a[k]
        lam_new[:] = lam
        F = F_table[i]
        status, its, norms = newton_step(a_new, lam_new, q_base, v_base, acc_base, F, P, Jinv, group, px, py,
                                         step_ints, step_floats, _active_functions(F, fn_work), work)
        iterations += its
        refreshes += norms[3]
        norms[3] = refreshes
        if status != CONVERGED:
            return status, i, iterations, norms.copy(), previous_total
        step_ints[3] = 0
        for k in range(nq):
            acc[k] = acc_base[k] + c_acc * a_new[k]
            q[k] = q_base[k] + h * h * bt * acc[k]
            v[k] = v_base[k] + h * gm * acc[k]
            a[k] = a_new[k]
        lam[:] = lam_new
        if project and nc > 0 and ints[0] < 0:
            for level in range(2):
                refreshes += _project_level_refined(v if level == 0 else a, lam, level, q, v, F, F1_table[i],
                                                    F2_table[i], P, Pc, A_work, with_lam, acc, c_acc, g_work,
                                                    d_work, d2_work, 8 + sweeps, pconst, w_work)
        elif project and nc > 0:
            for level in range(2):
                _project_level(v if level == 0 else a, lam, level, q, v, a, F, F1_table[i], F2_table[i], P, split,
                               frame_p_arr[0], ints[0], ints[1], qpx, qpy, cpx, cpy, sweeps, with_lam, acc, c_acc,
                               g_work, d_work)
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
                    if rec_energy[i, active[k]] < thr:
                        return SELECT, i, iterations, norms, previous_total
            continue
        # predictive: quasi-static modal load energy of every mode
        a_frame = np.empty(frame_pos.size)
        for k in range(frame_pos.size):
            a_frame[k] = a[frame_pos[k]]
        inertia = mass_gamma_frame @ a_frame
        change = False
        nxt = min(i + 1, F_table.shape[0] - 1)     # the coming step's load is known: wake before it acts
        F_next = F_table[nxt]
        for mode in range(m):
            f = 0.0
            f_next = 0.0
            for j in load_fns:
                if F[j] != 0.0:
                    f += F[j] * modal_patterns[j, mode]
                if F_next[j] != 0.0:
                    f_next += F_next[j] * modal_patterns[j, mode]
            inertial = 0.0
            for c in range(r):
                inertial += q[rho_pos[c]] * inertia[mode * r + c]
            f -= inertial
            f_next -= inertial
            predicted = 0.5 * max(f * f, f_next * f_next) / (omega[mode] * omega[mode])
            if rec_active[i, mode]:
                drop = thr / hysteresis
                if rec_energy[i, mode] < drop and predicted < drop and dwell_until[mode] <= t_table[i]:
                    change = True
            elif predicted > thr:
                change = True
            if change:
                return SELECT, i, iterations, norms, previous_total
    return DONE, i1, iterations, norms.copy(), previous_total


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
                work_arrays(1, 0, 0))
    constraint_max(np.zeros(1), np.ones(1), P, 0)
