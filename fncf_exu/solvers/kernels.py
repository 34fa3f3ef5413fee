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

CONVERGED, REFRESH, NOT_CONVERGED, NOT_FINITE, CONSTRAINTS_VIOLATED, TOO_LARGE = 0, 1, 2, 3, 4, 5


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
def newton_step(a, lam, q_base, acc_base, mass, kdiag, P, Jinv, pairs, px, py, ints, floats):
    """Modified Newton on (q̈, λ) from the guess (a, lam), in place. Returns (status, iterations, norms).

    ints = [d, r, L, m_active, n_pin, has_drive, n_rigid, max_iter, fresh]
    floats = [h, c_acc, β, β', θ(t), frame angle of Jinv, rtol, atol, contractivity]
    (packed: numba's dispatch cost grows with the argument count).
    """
    d, r, L, ma, n_pin, has_drive, n_rigid, max_iter, fresh = (ints[0], ints[1], ints[2], ints[3], ints[4],
                                                                ints[5] != 0, ints[6], ints[7], ints[8] != 0)
    h, c_acc, bt, beta_p, theta, frame0 = floats[0], floats[1], floats[2], floats[3], floats[4], floats[5]
    rtol, atol, contractivity = floats[6], floats[7], floats[8]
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


@njit(cache=True)
def _constraint_times(q, x, theta, d, r, L, ma, pairs, n_pin, has_drive, out):
    """out = C_q(q) x over orthonormality, bilinear, pin and drive rows."""
    rho0, dlt0, gam0 = d, d + r, d + r + ma
    n_orth = pairs.shape[0]
    for p in range(n_orth):
        ci, cj = pairs[p, 0], pairs[p, 1]
        s = 0.0
        for k in range(L):
            s += q[rho0 + ci * L + k] * x[rho0 + cj * L + k] + q[rho0 + cj * L + k] * x[rho0 + ci * L + k]
        out[p] = s
    for m in range(ma):
        for k in range(r):
            out[n_orth + m * r + k] = x[gam0 + m * r + k] - q[dlt0 + m] * x[rho0 + k] - x[dlt0 + m] * q[rho0 + k]
    row = n_orth + ma * r
    for k in range(n_pin):
        out[row + k] = x[k]
    if has_drive:
        out[row + n_pin] = x[rho0 + 1] * np.cos(theta) - x[rho0] * np.sin(theta)


@njit(cache=True)
def _violation(q, v, x, level, theta, omega, domega, d, r, L, ma, pairs, n_pin, has_drive, out):
    """level 1: C_q x + c_t (x = q̇); level 2: C_q x + (c̈ − C_q q̈)(q, q̇) (x = q̈). Max-norm returned."""
    _constraint_times(q, x, theta, d, r, L, ma, pairs, n_pin, has_drive, out)
    rho0, dlt0 = d, d + r
    c, s = np.cos(theta), np.sin(theta)
    n_orth = pairs.shape[0]
    row = n_orth + ma * r + n_pin
    if level == 1:
        if has_drive:
            out[row] -= omega * (q[rho0 + 1] * s + q[rho0] * c)
    else:
        for p in range(n_orth):
            ci, cj = pairs[p, 0], pairs[p, 1]
            acc = 0.0
            for k in range(L):
                acc += v[rho0 + ci * L + k] * v[rho0 + cj * L + k]
            out[p] += 2.0 * acc
        for m in range(ma):
            for k in range(r):
                out[n_orth + m * r + k] -= 2.0 * v[dlt0 + m] * v[rho0 + k]
        if has_drive:
            out[row] += (-2.0 * omega * (v[rho0 + 1] * s + v[rho0] * c) - domega * (q[rho0 + 1] * s + q[rho0] * c)
                         - omega * omega * (q[rho0 + 1] * c - q[rho0] * s))
    g = 0.0
    for i in range(out.size):
        g = max(g, abs(out[i]))
    return g


@njit(cache=True)
def _project_level(q, v, x, lam, level, Pc, Pq, frame0, theta, omega, domega, d, r, L, ma, pairs, n_pin, has_drive,
                   px, py, sweeps, with_lam, g, z):
    """x += Δx (and λ += μ at level 2), with [[M, C_qᵀ], [C_q, 0]] [Δx; μ] = [0; −violation]: the cached
    inverse's constraint columns Pc (made at frame angle frame0, rotated to q's), then up to ``sweeps``
    refinement sweeps on the remaining violation, stopped at round-off. Returns the applications made."""
    nq = q.size
    n = z.size
    phi = np.arctan2(q[d + 1], q[d]) - frame0
    scale = 0.0
    for i in range(nq):
        scale = max(scale, abs(x[i]))
    gmax = _violation(q, v, x, level, theta, omega, domega, d, r, L, ma, pairs, n_pin, has_drive, g)
    used = 0
    for sweep in range(sweeps + 1):
        if gmax <= 1e-15 * scale or gmax == 0.0:
            break
        z[:nq] = 0.0
        for i in range(nq, n):
            z[i] = -g[i - nq]
        _rotate(z, px, py, -phi)
        zc = z[nq:].copy()
        if level == 1 or not with_lam:
            y = Pq @ zc
        else:
            y = Pc @ zc
        for i in range(y.size):
            z[i] = y[i]
        _rotate(z, px, py, phi)
        for i in range(nq):
            x[i] += z[i]
        if level == 2 and with_lam:
            for i in range(nq, n):
                lam[i - nq] += z[i]
        used += 1
        if sweep < sweeps:
            previous = gmax
            gmax = _violation(q, v, x, level, theta, omega, domega, d, r, L, ma, pairs, n_pin, has_drive, g)
            if gmax > 0.5 * previous:       # round-off floor: further sweeps cannot help
                break
    return used


@njit(cache=True)
def project_state(q, v, a, acc, lam, Pc, Pq, frame0, theta, omega, domega, c_acc, d, r, L, ma, pairs, n_pin, has_drive,
                  px, py, sweeps, with_lam=True):
    """SPEC §10, in place: q̇ onto C_q q̇ + c_t = 0, then (q̈, λ) onto the acceleration constraints with
    the projected q̇, both mass-orthogonal; acc moves with q̈ as acc = acc_base + c_acc q̈ does.
    Returns the number of inverse applications (velocity + acceleration)."""
    nq = q.size
    nc = lam.size
    g = np.empty(nc)
    z = np.empty(nq + nc)
    used = _project_level(q, v, v, lam, 1, Pc, Pq, frame0, theta, omega, domega, d, r, L, ma, pairs, n_pin, has_drive,
                          px, py, sweeps, False, g, z)
    a_old = a.copy()
    used += _project_level(q, v, a, lam, 2, Pc, Pq, frame0, theta, omega, domega, d, r, L, ma, pairs, n_pin, has_drive,
                           px, py, sweeps, with_lam, g, z)
    for i in range(nq):
        acc[i] += c_acc * (a[i] - a_old[i])
    return used


def warm_up():
    """Compile (or load from the on-disk cache) outside any timed loop."""
    nq, nc = 4 + 3, 1 + 2 + 2 + 1
    q = np.zeros(nq)
    q[2] = 1.0
    eye = np.eye(nq + nc)
    pairs = np.zeros((1, 2), dtype=np.int64)
    idx = np.array([0, 2, 5], dtype=np.int64)
    newton_step(np.zeros(nq), np.zeros(nc), q, q, np.eye(nq), np.zeros(nq), np.zeros((nq, 2)), eye, pairs,
                idx, idx + 1, np.array([2, 2, 2, 1, 2, 1, 4, 1, 1], dtype=np.int64),
                np.array([1e-4, 1.0, 0.25, 1.0, 0.0, 0.0, 1e-10, 1e-15, 0.3]))
    constraint_max(q, 0.0, 2, 2, 2, 1, pairs, 2, True)
    m, n = 2, 3
    ints = np.array([2, 2, 2, 1, 2, 1, 4, 1, 1, 1, 2, 1], dtype=np.int64)
    floats = np.array([1e-4, 1.0, 0.25, 1.0, 0.0, 0.0, 1e-10, 1e-15, 0.3, 0.0, 0.5, 0.5, 0.0])
    integrate(q.copy(), np.zeros(nq), np.zeros(nq), np.zeros(nq), np.zeros(nc), np.eye(nq), np.zeros(nq),
              np.zeros((1, nq, 2)), np.zeros((n, 1)), np.zeros(n), np.arange(1, n + 1) * 1e-4, eye, pairs, idx,
              idx + 1, ints, floats, np.array([1.0, 0.0, 0.1, np.inf, 1.0, 1e-8, 1.0]), np.array([0], dtype=np.int64),
              np.ones(m), np.ones(m), np.zeros(m), np.zeros((1, m)), np.zeros((m * 2, 4)), np.zeros((n, m)), np.zeros((n, m)),
              np.zeros((n, m), dtype=np.bool_), np.zeros(n), np.zeros((n, m)), 0, 1, np.ascontiguousarray(eye[:, nq:]),
              np.ascontiguousarray(eye[:nq, nq:]), np.zeros((n, 2)))
    project_state(q.copy(), np.zeros(nq), np.zeros(nq), np.zeros(nq), np.zeros(nc), np.ascontiguousarray(eye[:, nq:]),
                  np.ascontiguousarray(eye[:nq, nq:]), 0.0, 0.0, 1.0, 0.0, 1.0, 2, 2, 2, 1, pairs, 2, True, idx, idx + 1, 2)


DONE, SELECT = 10, 11


@njit(cache=True)
def integrate(q, v, a, acc, lam, mass, kdiag, load_patterns, load_table, theta_table, t_table, Jinv, pairs, px, py,
              ints, floats, selection, active, omega, phi_max, dwell_until, modal_patterns, mass_gamma_frame,
              rec_delta, rec_delta_dot, rec_active, rec_residual, rec_energy, i0, i1, Pc, Pq, rate_table):
    """Steps i0..i1-1 of a run with tabulated loads and drive angles, recording as it goes.

    Returns (status, i, iterations, norms, previous_total): DONE after step i1-1; SELECT after step i
    when the basis may change its active set (the Python basis decides); REFRESH / NOT_CONVERGED /
    NOT_FINITE before step i, with the state left at step i-1.
    ints, floats: as :func:`newton_step`, ints extended by [project, refinement sweeps, project λ], floats by
    [α_m, α_f, γ, frame angle of Pc]. With project != 0, every converged step is followed by
    :func:`project_state` with Pc (constraint columns of [[M, C_qᵀ], [C_q, 0]]⁻¹) and rate_table[i] = [ω, ω̇]
    of the drive.
    selection = [rule (0 none, 1 predictive, 2 seed), threshold_abs, threshold_rel, previous total energy,
    hysteresis (predictive: drop below threshold / hysteresis), constraint tolerance, deflection limit]; a
    converged step whose constraints exceed the tolerance (CONSTRAINTS_VIOLATED) or whose deflection bound
    Σ|δ_k| max|φ_k| exceeds the limit (TOO_LARGE) stops the run, step i not kept.
    dwell_until: per mode, the first time at which it may be dropped.
    """
    d, r, ma = ints[0], ints[1], ints[3]
    h, c_acc, bt = floats[0], floats[1], floats[2]
    am, af, gm = floats[9], floats[10], floats[11]
    project, sweeps, frame0_p = ints[9] != 0, ints[10], floats[12]
    nq, nl, m = q.size, load_patterns.shape[0], omega.size
    n_rigid = d + r
    rule = int(selection[0])
    thr_abs, thr_rel, previous_total, hysteresis = selection[1], selection[2], selection[3], selection[4]
    step_floats = floats[:9].copy()
    step_ints = ints.copy()
    P = np.zeros((nq, r))
    a_new = np.empty(nq)
    lam_new = np.empty(lam.size)
    q_base = np.empty(nq)
    v_base = np.empty(nq)
    acc_base = np.empty(nq)
    iterations = 0
    norms = np.zeros(3)
    for i in range(i0, i1):
        for k in range(nq):
            q_base[k] = q[k] + h * v[k] + h * h * (0.5 - bt) * acc[k]
            v_base[k] = v[k] + h * (1 - gm) * acc[k]
            acc_base[k] = (af * a[k] - am * acc[k]) / (1 - am)
            a_new[k] = a[k]
        lam_new[:] = lam
        P[:, :] = 0.0
        for j in range(nl):
            value = load_table[i, j]
            if value != 0.0:                  # most DEM patterns are idle at any step
                for row in range(nq):
                    for c in range(r):
                        P[row, c] += value * load_patterns[j, row, c]
        step_floats[4] = theta_table[i]
        status, its, norms = newton_step(a_new, lam_new, q_base, acc_base, mass, kdiag, P, Jinv, pairs, px, py,
                                         step_ints, step_floats)
        iterations += its
        if status != CONVERGED:
            return status, i, iterations, norms, previous_total
        step_ints[8] = 0
        for k in range(nq):
            acc[k] = acc_base[k] + c_acc * a_new[k]
            q[k] = q_base[k] + h * h * bt * acc[k]
            v[k] = v_base[k] + h * gm * acc[k]
            a[k] = a_new[k]
        lam[:] = lam_new
        if project:
            project_state(q, v, a, acc, lam, Pc, Pq, frame0_p, theta_table[i], rate_table[i, 0], rate_table[i, 1], c_acc,
                          d, r, ints[2], ma, pairs, ints[4], ints[5] != 0, px, py, sweeps, ints[11] != 0)
        rec_residual[i] = constraint_max(q, theta_table[i], d, r, ints[2], ma, pairs, ints[4], ints[5] != 0)
        if not rec_residual[i] <= selection[5]:
            norms[1] = rec_residual[i]
            return CONSTRAINTS_VIOLATED, i, iterations, norms, previous_total
        total = 0.0
        bound = 0.0
        for k in range(ma):
            mode = active[k]
            bound += abs(q[n_rigid + k]) * phi_max[mode]
            rec_delta[i, mode] = q[n_rigid + k]
            rec_delta_dot[i, mode] = v[n_rigid + k]
            rec_active[i, mode] = True
            e = 0.5 * v[n_rigid + k] ** 2 + 0.5 * (omega[mode] * q[n_rigid + k]) ** 2
            rec_energy[i, mode] = e
            total += e
        if bound > selection[6]:             # Σ|δ_k| max|φ_k| bounds every nodal deflection
            norms[2] = bound
            return TOO_LARGE, i, iterations, norms, previous_total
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
        a_frame = a[:n_rigid]
        inertia = mass_gamma_frame @ a_frame
        change = False
        nxt = min(i + 1, load_table.shape[0] - 1)     # the coming step's load is known: wake before it acts
        for mode in range(m):
            f = 0.0
            f_next = 0.0
            for j in range(nl):
                if load_table[i, j] != 0.0:
                    f += load_table[i, j] * modal_patterns[j, mode]
                if load_table[nxt, j] != 0.0:
                    f_next += load_table[nxt, j] * modal_patterns[j, mode]
            inertial = 0.0
            for c in range(r):
                inertial += q[d + c] * inertia[mode * r + c]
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
    return DONE, i1, iterations, norms, previous_total
