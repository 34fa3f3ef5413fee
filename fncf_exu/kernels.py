"""Compiled Newton loop of one generalized-α step for an FNCF system (numba).

Same equations as :class:`fncf_exu.system.AssembledProblem` + :meth:`GeneralizedAlpha.step`, written
as one compiled call per step: a Python-level Newton iteration costs 15–30 µs in call overhead
whatever the mode count (SPEC §5), which would hide what a smaller basis saves. The numpy path stays
the reference; ``tests/test_kernels.py`` checks that both agree.

Status codes returned by :func:`newton_step`: 0 converged, 1 the (stale) iteration matrix contracts
too slowly (refresh it at the returned iterate), 2 not converged in ``max_iter``, 3 not finite.
"""
import numpy as np
from numba import njit

CONVERGED, REFRESH, NOT_CONVERGED, NOT_FINITE = 0, 1, 2, 3


@njit(cache=True)
def _residual(q, a, lam, mass, kdiag, P, theta, d, r, L, ma, pairs, n_pin, has_drive, beta_p, out):
    """out[:nq] = −(M a + K q − P ρ + C_qᵀ λ), out[nq:] = −β' c(q)."""
    nq = q.size
    n_orth = pairs.shape[0]
    rho0 = d
    dlt0 = d + r
    gam0 = d + r + ma
    res = mass @ a
    for i in range(nq):
        res[i] += kdiag[i] * q[i]
    for i in range(nq):
        acc = 0.0
        for k in range(r):
            acc += P[i, k] * q[rho0 + k]
        res[i] -= acc
    # orthonormality a_i·a_j − δ_ij
    for p in range(n_orth):
        ci, cj = pairs[p, 0], pairs[p, 1]
        s = 0.0
        for k in range(L):
            s += q[rho0 + ci * L + k] * q[rho0 + cj * L + k]
            res[rho0 + ci * L + k] += lam[p] * q[rho0 + cj * L + k]
            res[rho0 + cj * L + k] += lam[p] * q[rho0 + ci * L + k]
        out[nq + p] = -beta_p * (s - (1.0 if ci == cj else 0.0))
    # bilinear γ_k − δ_k ρ
    for m in range(ma):
        dm = q[dlt0 + m]
        acc = 0.0
        for k in range(r):
            lk = lam[n_orth + m * r + k]
            res[gam0 + m * r + k] += lk
            res[rho0 + k] -= dm * lk
            acc += lk * q[rho0 + k]
            out[nq + n_orth + m * r + k] = -beta_p * (q[gam0 + m * r + k] - dm * q[rho0 + k])
        res[dlt0 + m] -= acc
    row = n_orth + ma * r
    for k in range(n_pin):
        res[k] += lam[row + k]
        out[nq + row + k] = -beta_p * q[k]
    row += n_pin
    if has_drive:
        c, s = np.cos(theta), np.sin(theta)
        res[rho0] -= s * lam[row]
        res[rho0 + 1] += c * lam[row]
        out[nq + row] = -beta_p * (q[rho0 + 1] * c - q[rho0] * s)
    for i in range(nq):
        out[i] = -res[i]


@njit(cache=True)
def _rotate(x, px, py, phi):
    c, s = np.cos(phi), np.sin(phi)
    for i in range(px.size):
        xa, ya = x[px[i]], x[py[i]]
        x[px[i]] = c * xa - s * ya
        x[py[i]] = s * xa + c * ya


@njit(cache=True)
def newton_step(a, lam, q_base, v_base, acc_base, h, coeffs, mass, kdiag, P, theta, Jinv, frame0,
                d, r, L, ma, pairs, n_pin, has_drive, px, py, n_rigid, rtol, atol, max_iter, contractivity,
                fresh):
    """Modified Newton on (q̈, λ) from the guess (a, lam), in place. Returns (status, iterations, norms)."""
    c_acc, bt, gm, beta_p = coeffs[0], coeffs[1], coeffs[2], coeffs[3]
    nq = a.size
    n = nq + lam.size
    rhs = np.empty(n)
    q = np.empty(nq)
    err_prev = np.inf
    norms = np.zeros(3)
    for it in range(1, max_iter + 1):
        for i in range(nq):
            q[i] = q_base[i] + h * h * bt * (acc_base[i] + c_acc * a[i])
        _residual(q, a, lam, mass, kdiag, P, theta, d, r, L, ma, pairs, n_pin, has_drive, beta_p, rhs)
        rmax = 0.0
        for i in range(n):
            if not np.isfinite(rhs[i]):
                return NOT_FINITE, it, norms
            v = abs(rhs[i])
            if i < nq and v > rmax:
                rmax = v
        gmax = 0.0
        for i in range(nq, n):
            gmax = max(gmax, abs(rhs[i]) / beta_p)
        phi = np.arctan2(q[d + 1], q[d]) - frame0
        _rotate(rhs, px, py, -phi)
        dx = Jinv @ rhs
        _rotate(dx, px, py, phi)
        # position-level increments per group, against rtol·|q| + atol
        dq_rigid, q_rigid, dq_flex, q_flex = 0.0, 0.0, 0.0, 0.0
        for i in range(nq):
            a[i] += dx[i]
            dqi = abs(dx[i]) / beta_p
            qi = abs(q[i])
            if i < n_rigid:
                dq_rigid = max(dq_rigid, dqi)
                q_rigid = max(q_rigid, qi)
            else:
                dq_flex = max(dq_flex, dqi)
                q_flex = max(q_flex, qi)
        for i in range(nq, n):
            lam[i - nq] += dx[i]
        err = dq_rigid / (rtol * q_rigid + atol)
        if nq > n_rigid:
            err = max(err, dq_flex / (rtol * q_flex + atol))
        norms[0], norms[1], norms[2] = rmax, gmax, err
        if not np.isfinite(err):
            return NOT_FINITE, it, norms
        if err <= 1.0:
            return CONVERGED, it, norms
        contraction = err / err_prev
        err_prev = err
        if contraction > contractivity and not fresh:
            return REFRESH, it, norms
    return NOT_CONVERGED, max_iter, norms


@njit(cache=True)
def constraint_max(q, theta, d, r, L, ma, pairs, n_pin, has_drive):
    """max |c(q)| over orthonormality, bilinear, pin and drive constraints."""
    out = 0.0
    rho0, dlt0, gam0 = d, d + r, d + r + ma
    for p in range(pairs.shape[0]):
        ci, cj = pairs[p, 0], pairs[p, 1]
        s = 0.0
        for k in range(L):
            s += q[rho0 + ci * L + k] * q[rho0 + cj * L + k]
        out = max(out, abs(s - (1.0 if ci == cj else 0.0)))
    for m in range(ma):
        for k in range(r):
            out = max(out, abs(q[gam0 + m * r + k] - q[dlt0 + m] * q[rho0 + k]))
    for k in range(n_pin):
        out = max(out, abs(q[k]))
    if has_drive:
        out = max(out, abs(q[rho0 + 1] * np.cos(theta) - q[rho0] * np.sin(theta)))
    return out


def warm_up():
    """Compile (or load from the on-disk cache) outside any timed loop."""
    nq, nc = 4 + 3, 1 + 2 + 2 + 1
    q = np.zeros(nq)
    q[2] = 1.0
    eye = np.eye(nq + nc)
    pairs = np.zeros((1, 2), dtype=np.int64)
    idx = np.array([0, 2, 5], dtype=np.int64)
    newton_step(np.zeros(nq), np.zeros(nc), q, q, q, 1e-4, np.ones(4), np.eye(nq), np.zeros(nq),
                np.zeros((nq, 2)), 0.0, eye, 0.0, 2, 2, 2, 1, pairs, 2, True, idx, idx + 1, 4,
                1e-10, 1e-15, 1, 0.3, True)
    constraint_max(q, 0.0, 2, 2, 2, 1, pairs, 2, True)
