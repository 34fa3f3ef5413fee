"""numba kernels of the two-way drum's per-step geometry and books (:mod:`fncf_exu.rotor.two_way`): which spheres
are near the rotor and their colours, proxy placement on the deformed boundary, the step's contacts from pymunk's
batch buffers, and the contact impulses onto the modal structure. Each replaces a chain of small numpy calls whose
call overhead was most of the coupling's cost; the algebra is the numpy version's, term by term."""
import math

import numpy as np
from numba import carray, njit

_EPS = np.finfo(np.float64).eps * 0.5          # LAPACK dlamch('E')


@njit(cache=True)
def eig2(a, b, c):
    """Eigenvalues (ascending) and the first eigenvector of [[a, b], [b, c]], as LAPACK's dsyevd (numpy's eigh,
    lower) gives them for 2×2 (dlaev2 in dsteqr, then the ascending sort): (l0, l1, v0x, v0y)."""
    tst = abs(b)
    if tst == 0.0 or tst <= math.sqrt(abs(a)) * math.sqrt(abs(c)) * _EPS:
        if a <= c:
            return a, c, 1.0, 0.0
        return c, a, 0.0, 1.0
    sm = a + c
    df = a - c
    adf = abs(df)
    tb = b + b
    ab = abs(tb)
    if abs(a) > abs(c):
        acmx, acmn = a, c
    else:
        acmx, acmn = c, a
    if adf > ab:
        rt = adf * math.sqrt(1.0 + (ab / adf) ** 2)
    elif adf < ab:
        rt = ab * math.sqrt(1.0 + (adf / ab) ** 2)
    else:
        rt = ab * math.sqrt(2.0)
    if sm < 0.0:
        rt1 = 0.5 * (sm - rt)
        sgn1 = -1
        rt2 = (acmx / rt1) * acmn - (b / rt1) * b
    elif sm > 0.0:
        rt1 = 0.5 * (sm + rt)
        sgn1 = 1
        rt2 = (acmx / rt1) * acmn - (b / rt1) * b
    else:
        rt1 = 0.5 * rt
        rt2 = -0.5 * rt
        sgn1 = 1
    if df >= 0.0:
        cs = df + rt
        sgn2 = 1
    else:
        cs = df - rt
        sgn2 = -1
    if abs(cs) > ab:
        ct = -tb / cs
        sn1 = 1.0 / math.sqrt(1.0 + ct * ct)
        cs1 = ct * sn1
    elif ab == 0.0:
        cs1, sn1 = 1.0, 0.0
    else:
        tn = -cs / tb
        cs1 = 1.0 / math.sqrt(1.0 + tn * tn)
        sn1 = tn * cs1
    if sgn1 == sgn2:
        tn = cs1
        cs1 = -sn1
        sn1 = tn
    if rt2 < rt1:
        return rt2, rt1, -sn1, cs1
    return rt1, rt2, cs1, sn1


@njit(cache=True)
def near_and_colour(pos, vel, dt, cth, sth, q, phi_max, hub_radius, e_r, e_t, mid, half, hw, radius, prev_colour,
                    prev_near, n_colours, p_body, near, colour):
    """Fills p_body (n, 2, the predicted body-frame centres), near (n, pieces) and colour (n; -1 far); returns
    (-1, or the first sphere that finds no free colour; the number of spheres whose colour or near pieces
    changed)."""
    n, n_pieces = near.shape
    v2max = 0.0
    for i in range(n):
        v2max = max(v2max, vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1])
    vmax = math.sqrt(v2max)
    bound = 0.0
    for k in range(q.shape[0]):
        bound += abs(q[k]) * phi_max[k]
    limit = radius + (bound + 5e-4 + 2 * vmax * dt)
    used = np.zeros((n_pieces, n_colours), dtype=np.bool_)
    for i in range(n):
        px = pos[i, 0] + vel[i, 0] * dt               # pymunk moves the spheres first
        py = pos[i, 1] + vel[i, 1] * dt
        bx = px * cth + py * sth                      # Rᵀ x
        by = -px * sth + py * cth
        p_body[i, 0], p_body[i, 1] = bx, by
        any_near = False
        # (sqrt, not hypot: a proximity test with margin, and hypot is several times slower)
        near[i, 0] = math.sqrt(bx * bx + by * by) - hub_radius < limit
        any_near |= near[i, 0]
        for k in range(n_pieces - 1):
            qs = abs(bx * e_r[k, 0] + by * e_r[k, 1] - mid) - half
            qt = abs(bx * e_t[k, 0] + by * e_t[k, 1]) - hw
            qs0, qt0 = max(qs, 0.0), max(qt, 0.0)
            d = math.sqrt(qs0 * qs0 + qt0 * qt0) + min(max(qs, qt), 0.0)
            near[i, k + 1] = d < limit
            any_near |= near[i, k + 1]
        colour[i] = -1
        if not any_near:
            continue
        c = prev_colour[i]
        if c >= 0:
            for p in range(n_pieces):
                if near[i, p] and used[p, c]:
                    c = -1
                    break
        if c < 0:
            for cc in range(n_colours):
                free = True
                for p in range(n_pieces):
                    if near[i, p] and used[p, cc]:
                        free = False
                        break
                if free:
                    c = cc
                    break
        if c < 0:
            return i, 0
        colour[i] = c
        for p in range(n_pieces):
            if near[i, p]:
                used[p, c] = True
    dirty = 0
    for i in range(n):
        changed = colour[i] != prev_colour[i]
        if not changed and colour[i] >= 0:
            for p in range(n_pieces):
                changed |= near[i, p] != prev_near[i, p]
        dirty += changed
    return -1, dirty


@njit(cache=True)
def same(a, b):
    if a.shape[0] != b.shape[0]:
        return False
    for i in range(a.shape[0]):
        if a[i] != b[i]:
            return False
    return True



@njit(cache=True, inline="always")
def _closest_candidate(px, py, cand, n_candidates, a, e, e2):
    """(edge, its parameter s) of the candidate edge nearest to (px, py); inlined: no call per search."""
    best, best_gap, best_s = -1, np.inf, 0.0
    for j in range(n_candidates):
        k = cand[j]
        rx = px - a[k, 0]
        ry = py - a[k, 1]
        s = min(max((rx * e[k, 0] + ry * e[k, 1]) / e2[k], 0.0), 1.0)
        gx = rx - s * e[k, 0]
        gy = ry - s * e[k, 1]
        g = gx * gx + gy * gy
        if g < best_gap:
            best, best_gap, best_s = k, g, s
    return best, best_s

@njit(cache=True)
def nearest_edge(px, py, a, e, e2, midpoints, n_candidates):
    """(edge, s) of the nearest boundary edge among the n_candidates with the nearest midpoints (ContactMapper)."""
    n_e = a.shape[0]
    cand = np.full(n_candidates, -1)
    cd = np.full(n_candidates, np.inf)
    for k in range(n_e):
        dx = px - midpoints[k, 0]
        dy = py - midpoints[k, 1]
        d = dx * dx + dy * dy
        if d < cd[n_candidates - 1]:
            j = n_candidates - 1
            while j > 0 and cd[j - 1] > d:
                cd[j] = cd[j - 1]
                cand[j] = cand[j - 1]
                j -= 1
            cd[j] = d
            cand[j] = k
    return _closest_candidate(px, py, cand, n_candidates, a, e, e2)


def edge_grid(midpoints, cells=12):
    """The edges' midpoints binned on a cells × cells grid for :func:`nearest_edge_grid`: (cell starts, the edges
    cell by cell, [x0, y0, cell size, margin, cells])."""
    midpoints = np.asarray(midpoints, dtype=float)
    lo, hi = midpoints.min(axis=0), midpoints.max(axis=0)
    pad = 1e-6 * float(np.max(hi - lo)) + 1e-12
    h = (float(np.max(hi - lo)) + 2 * pad) / cells
    ij = np.clip(np.floor((midpoints - (lo - pad)) / h).astype(np.int64), 0, cells - 1)
    cell = ij[:, 0] * cells + ij[:, 1]
    order = np.argsort(cell, kind="stable")
    start = np.searchsorted(cell[order], np.arange(cells * cells + 1)).astype(np.int64)
    # margin: the bound below is exact up to the rounding of the binning (~1e-17 m)
    return start, order.astype(np.int64), np.array([lo[0] - pad, lo[1] - pad, h, 1e-12, cells], dtype=float)


NO_GRID = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0))


@njit(cache=True)
def nearest_edge_grid(px, py, a, e, e2, midpoints, n_candidates, grid):
    """:func:`nearest_edge` (the same edge and s, bit for bit) with the midpoints binned (:func:`edge_grid`; an
    empty grid: the full scan): rings of cells around the point until no unvisited cell can hold a midpoint as
    near as the n_candidates-th nearest. The candidates are the nearest by (distance, edge index), the full scan's
    order."""
    start, items, par = grid
    if par.size == 0 or not (math.isfinite(px) and math.isfinite(py)):
        return nearest_edge(px, py, a, e, e2, midpoints, n_candidates)
    x0, y0, h, margin, cells = par[0], par[1], par[2], par[3], int(par[4])
    ci = min(max(int(math.floor((px - x0) / h)), 0), cells - 1)
    cj = min(max(int(math.floor((py - y0) / h)), 0), cells - 1)
    last = n_candidates - 1
    cand = np.full(n_candidates, -1)
    cd = np.full(n_candidates, np.inf)
    ring = 0
    while True:
        for i in range(max(ci - ring, 0), min(ci + ring, cells - 1) + 1):
            side = i == ci - ring or i == ci + ring
            for j in range(max(cj - ring, 0), min(cj + ring, cells - 1) + 1):
                if not side and j != cj - ring and j != cj + ring:
                    continue
                cell = i * cells + j
                for t in range(start[cell], start[cell + 1]):
                    k = items[t]
                    dx = px - midpoints[k, 0]
                    dy = py - midpoints[k, 1]
                    d = dx * dx + dy * dy
                    if d < cd[last] or (d == cd[last] and k < cand[last]):
                        u = last
                        while u > 0 and (cd[u - 1] > d or (cd[u - 1] == d and cand[u - 1] > k)):
                            cd[u] = cd[u - 1]
                            cand[u] = cand[u - 1]
                            u -= 1
                        cd[u] = d
                        cand[u] = k
        # the nearest an unvisited cell's midpoint can be
        bound = np.inf
        if ci - ring > 0:
            bound = min(bound, px - (x0 + (ci - ring) * h))
        if ci + ring < cells - 1:
            bound = min(bound, x0 + (ci + ring + 1) * h - px)
        if cj - ring > 0:
            bound = min(bound, py - (y0 + (cj - ring) * h))
        if cj + ring < cells - 1:
            bound = min(bound, y0 + (cj + ring + 1) * h - py)
        if bound == np.inf:
            break                                       # every cell visited
        bound -= margin
        if cand[last] >= 0 and bound > 0 and cd[last] < bound * bound:
            break
        ring += 1
    return _closest_candidate(px, py, cand, n_candidates, a, e, e2)


@njit(cache=True)
def place(p_body, active, theta, w, cth, sth, q, v, modes_n, low_idx, edge_i, edge_j, a, e, e2, midpoints,
          n_candidates, j_last, correction, offset_factor, lever, dt, gx, gy, min_mobility, out, grid):
    """Proxy states of the active spheres, rows of ``out`` (k, 17): mass, moment, cog_local (2), angle, origin (2),
    velocity (2), ω, the cog (2), cog velocity (2) and ω just before the impulses (out[:, 10:15]), and the force
    −M g that cancels pymunk's gravity on the proxy (out[:, 15:17])."""
    k_n = active.shape[0]
    m = q.shape[0]
    n_low = low_idx.shape[0]
    phi_low = np.empty((k_n, n_low, 2))
    p_star = np.empty((k_n, 2))
    u = np.empty((k_n, 2))
    du = np.empty((k_n, 2))
    beta = np.empty(k_n)
    beta_dot = np.empty(k_n)
    for r in range(k_n):
        px, py = p_body[active[r], 0], p_body[active[r], 1]
        edge, s = nearest_edge_grid(px, py, a, e, e2, midpoints, n_candidates, grid)
        ni, nj = edge_i[edge], edge_j[edge]
        p_star[r, 0] = a[edge, 0] + s * e[edge, 0]
        p_star[r, 1] = a[edge, 1] + s * e[edge, 1]
        ux = uy = dux = duy = rux = ruy = rvx = rvy = 0.0
        for k in range(m):
            fx = (1.0 - s) * modes_n[ni, k, 0] + s * modes_n[nj, k, 0]
            fy = (1.0 - s) * modes_n[ni, k, 1] + s * modes_n[nj, k, 1]
            ux += fx * q[k]
            uy += fy * q[k]
            dux += fx * v[k]
            duy += fy * v[k]
            dx = modes_n[nj, k, 0] - modes_n[ni, k, 0]
            dy = modes_n[nj, k, 1] - modes_n[ni, k, 1]
            rux += dx * q[k]
            ruy += dy * q[k]
            rvx += dx * v[k]
            rvy += dy * v[k]
        u[r, 0], u[r, 1], du[r, 0], du[r, 1] = ux, uy, dux, duy
        beta[r] = (e[edge, 0] * ruy - e[edge, 1] * rux) / e2[edge]
        beta_dot[r] = (e[edge, 0] * rvy - e[edge, 1] * rvx) / e2[edge]
        for kk in range(n_low):
            k = low_idx[kk]
            phi_low[r, kk, 0] = (1.0 - s) * modes_n[ni, k, 0] + s * modes_n[nj, k, 0]
            phi_low[r, kk, 1] = (1.0 - s) * modes_n[ni, k, 1] + s * modes_n[nj, k, 1]
    # the other contacts move this one's surface in the same step (see two_way.OFFSET_FACTOR)
    offset = np.zeros((k_n, 2))
    if correction and k_n > 1:
        am = np.empty((k_n, n_low))
        total = np.zeros(n_low)
        for r in range(k_n):
            jx, jy = j_last[active[r], 0], j_last[active[r], 1]
            jbx = jx * cth + jy * sth
            jby = -jx * sth + jy * cth
            for kk in range(n_low):
                am[r, kk] = phi_low[r, kk, 0] * jbx + phi_low[r, kk, 1] * jby
                total[kk] += am[r, kk]
        for r in range(k_n):
            ox = oy = 0.0
            for kk in range(n_low):
                t = total[kk] - am[r, kk]
                ox += phi_low[r, kk, 0] * t
                oy += phi_low[r, kk, 1] * t
            ox *= offset_factor
            oy *= offset_factor
            offset[r, 0] = ox * cth - oy * sth
            offset[r, 1] = ox * sth + oy * cth
    for r in range(k_n):
        m00 = m01 = m11 = 0.0
        for kk in range(n_low):
            fx, fy = phi_low[r, kk, 0], phi_low[r, kk, 1]
            m00 += fx * fx
            m01 += fx * fy
            m11 += fy * fy
        l0, l1, vx, vy = eig2(m00, m01, m11)
        l1 = max(l1 - l0, min_mobility)
        l0 = max(l0, min_mobility)
        cl_x = p_star[r, 0] + lever * vx
        cl_y = p_star[r, 1] + lever * vy
        alpha = theta + beta[r]
        ca, sa = math.cos(alpha), math.sin(alpha)
        xdx = p_star[r, 0] + u[r, 0]
        xdy = p_star[r, 1] + u[r, 1]
        xsx = xdx * cth - xdy * sth                     # world contact point on the deformed boundary
        xsy = xdx * sth + xdy * cth
        vbx = w * -xdy + du[r, 0]
        vby = w * xdx + du[r, 1]
        vsx = vbx * cth - vby * sth + offset[r, 0]
        vsy = vbx * sth + vby * cth + offset[r, 1]
        omega_p = w + beta_dot[r]
        dx = cl_x - p_star[r, 0]
        dy = cl_y - p_star[r, 1]
        rx = ca * dx - sa * dy
        ry = sa * dx + ca * dy
        cx, cy = xsx + rx, xsy + ry
        vcx = vsx + omega_p * -ry
        vcy = vsy + omega_p * rx
        # pymunk moves bodies first, then takes each contact's bounce from the velocities, then adds (g + f/M)·dt:
        # with the force −M g the proxy moves with the boundary at all three (a velocity set g·dt below it instead
        # gave every resting contact a bounce of e·g·dt and made it chatter)
        vsetx, vsety = vcx, vcy
        a_set = alpha - omega_p * dt
        csx = cx - vsetx * dt
        csy = cy - vsety * dt
        cs, ss = math.cos(a_set), math.sin(a_set)
        out[r, 0] = 1.0 / l0
        out[r, 1] = lever * lever / l1
        out[r, 2], out[r, 3] = cl_x, cl_y
        out[r, 4] = a_set
        out[r, 5] = csx - (cs * cl_x - ss * cl_y)
        out[r, 6] = csy - (ss * cl_x + cs * cl_y)
        out[r, 7], out[r, 8] = vsetx, vsety
        out[r, 9] = omega_p
        out[r, 10], out[r, 11] = cx, cy
        out[r, 12], out[r, 13] = vcx, vcy
        out[r, 14] = omega_p
        out[r, 15], out[r, 16] = -out[r, 0] * gx, -out[r, 0] * gy


@njit(cache=True)
def _lexsort4(af, n):
    """np.lexsort of the rows of af[:n] by columns 0 (primary), 1, 2, 3: a stable sort on column 0, then the runs
    of equal column 0 (rare: points coincide) sorted stably by the rest."""
    key = np.empty(n)
    for t in range(n):
        key[t] = af[t, 0]
    idx = np.argsort(key, kind="mergesort")
    start = 0
    while start < n:
        end = start + 1
        while end < n and af[idx[end], 0] == af[idx[start], 0]:
            end += 1
        for t in range(start + 1, end):               # insertion: moves only past strictly greater rows
            x = idx[t]
            u = t
            while u > start and _row_less(af, x, idx[u - 1]):
                idx[u] = idx[u - 1]
                u -= 1
            idx[u] = x
        start = end
    return idx


@njit(cache=True)
def _row_less(af, x, y):
    for c in range(1, 4):
        if af[x, c] < af[y, c]:
            return True
        if af[x, c] > af[y, c]:
            return False
    return False


@njit(cache=True)
def contacts(ids, fb, ai, af, rows_sorted, order, sphere_row, vel, omega, gx, gy, dt, placed_row, placed,
             rotor_row, pos_out, vel_out, omega_out, points, impulses, sphere_of):
    """The step's contacts from pymunk's batch buffers (bodies: id; cog, velocity, ω; arbiters: body ids,
    impulse on A, contact points). ``rows_sorted``/``order``: the bodies' ids sorted and their rows. Bodies before
    the impulses: spheres v + g dt, the kinematic rotor (``rotor_row`` ≥ 0) ω after, proxies (rows
    ``placed_row``) their placed cog / velocity / ω ``placed`` (k, 5), the rest at rest. Writes the spheres'
    new states and the rotor contacts (world points, impulses on the rotor, the sphere); returns (number of
    rotor contacts, DEM dissipation, the rotor's work on the spheres at its pre-impulse velocity, the rotor
    impulses' sum x, y and largest norm)."""
    nb = ids.shape[0]
    cog = fb[:, 0:2].copy()
    v0 = np.zeros((nb, 2))
    w0 = np.zeros(nb)
    is_rotor = np.zeros(nb, dtype=np.bool_)
    sphere_index = np.full(nb, -1)
    for i in range(sphere_row.shape[0]):
        r = sphere_row[i]
        v0[r, 0] = vel[i, 0] + gx * dt
        v0[r, 1] = vel[i, 1] + gy * dt
        w0[r] = omega[i]
        sphere_index[r] = i
    if rotor_row >= 0:
        w0[rotor_row] = fb[rotor_row, 4]
        is_rotor[rotor_row] = True
    for k in range(placed_row.shape[0]):
        r = placed_row[k]
        cog[r, 0], cog[r, 1] = placed[k, 0], placed[k, 1]
        v0[r, 0], v0[r, 1] = placed[k, 2], placed[k, 3]
        w0[r] = placed[k, 4]
        is_rotor[r] = True
    for i in range(sphere_row.shape[0]):
        r = sphere_row[i]
        pos_out[i, 0], pos_out[i, 1] = fb[r, 0], fb[r, 1]
        vel_out[i, 0], vel_out[i, 1] = fb[r, 2], fb[r, 3]
        omega_out[i] = fb[r, 4]
    n_arb = ai.shape[0]
    # pymunk lists arbiters in hash order (of ids that differ run to run): sums go in the order of where they are
    idx = _lexsort4(af, n_arb)
    dissipation = 0.0
    rotor_work = 0.0
    n_rot = 0
    jsx = jsy = jmax = 0.0
    for t in range(n_arb):
        x = idx[t]
        cnt = ai[x, 2]
        if cnt <= 0:
            continue
        p1x = 0.5 * (af[x, 2] + af[x, 4])
        p1y = 0.5 * (af[x, 3] + af[x, 5])
        if cnt == 2:
            px = 0.5 * (p1x + 0.5 * (af[x, 6] + af[x, 8]))
            py = 0.5 * (p1y + 0.5 * (af[x, 7] + af[x, 9]))
        else:
            px, py = p1x, p1y
        ra = order[np.searchsorted(rows_sorted, ai[x, 0])]
        rb = order[np.searchsorted(rows_sorted, ai[x, 1])]
        jx, jy = af[x, 0], af[x, 1]
        # rigid-body point velocities before and after the impulses
        rax, ray = px - cog[ra, 0], py - cog[ra, 1]
        rbx, rby = px - cog[rb, 0], py - cog[rb, 1]
        va0x, va0y = v0[ra, 0] - w0[ra] * ray, v0[ra, 1] + w0[ra] * rax
        va1x, va1y = fb[ra, 2] - fb[ra, 4] * ray, fb[ra, 3] + fb[ra, 4] * rax
        vb0x, vb0y = v0[rb, 0] - w0[rb] * rby, v0[rb, 1] + w0[rb] * rbx
        vb1x, vb1y = fb[rb, 2] - fb[rb, 4] * rby, fb[rb, 3] + fb[rb, 4] * rbx
        dvx = 0.5 * (va0x + va1x) - 0.5 * (vb0x + vb1x)
        dvy = 0.5 * (va0y + va1y) - 0.5 * (vb0y + vb1y)
        dissipation -= jx * dvx + jy * dvy
        if is_rotor[ra] or is_rotor[rb]:
            points[n_rot, 0], points[n_rot, 1] = px, py
            if is_rotor[ra]:
                impulses[n_rot, 0], impulses[n_rot, 1] = jx, jy
                sphere_of[n_rot] = sphere_index[rb]
                rotor_work -= jx * va0x + jy * va0y
            else:
                impulses[n_rot, 0], impulses[n_rot, 1] = -jx, -jy
                sphere_of[n_rot] = sphere_index[ra]
                rotor_work -= -jx * vb0x - jy * vb0y
            jsx += impulses[n_rot, 0]
            jsy += impulses[n_rot, 1]
            jmax = max(jmax, math.sqrt(jx * jx + jy * jy))
            n_rot += 1
    return n_rot, dissipation, rotor_work, jsx, jsy, jmax


@njit(cache=True)
def predict(j_last, impulses, sphere_of, n_rot, gain):
    """j_last ← j_last + gain (this step's rotor impulse per sphere − j_last)."""
    new = np.zeros_like(j_last)
    for k in range(n_rot):
        i = sphere_of[k]
        new[i, 0] += impulses[k, 0]
        new[i, 1] += impulses[k, 1]
    for i in range(j_last.shape[0]):
        j_last[i, 0] += gain * (new[i, 0] - j_last[i, 0])
        j_last[i, 1] += gain * (new[i, 1] - j_last[i, 1])


@njit(cache=True)
def couple(points, impulses, cth, sth, a, e, e2, midpoints, n_candidates, edge_i, edge_j, modes_n, low, modal):
    """:func:`couple_grid` with the full scan for the nearest edges."""
    return couple_grid(points, impulses, cth, sth, a, e, e2, midpoints, n_candidates, edge_i, edge_j, modes_n, low,
                       modal, (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0)))


@njit(cache=True)
def couple_grid(points, impulses, cth, sth, a, e, e2, midpoints, n_candidates, edge_i, edge_j, modes_n, low, modal,
                grid):
    """Rotor contact impulses (world) onto the boundary nodes as ContactMapper.map (force and moment conserved),
    then Φᵀj into ``modal`` (m). Returns (world moment about the pin, the structure's received impulse (world x,
    y), the cross-term energy of the low modes' jump between the contacts)."""
    k_n = points.shape[0]
    m = modal.shape[0]
    modal[:] = 0.0
    per = np.zeros((k_n, m))
    moment = 0.0
    sx = sy = 0.0
    for r in range(k_n):
        wx, wy = points[r, 0], points[r, 1]
        fx0, fy0 = impulses[r, 0], impulses[r, 1]
        moment += wx * fy0 - wy * fx0
        px = wx * cth + wy * sth                       # body frame: x @ R
        py = -wx * sth + wy * cth
        fx = fx0 * cth + fy0 * sth
        fy = -fx0 * sth + fy0 * cth
        edge, s = nearest_edge_grid(px, py, a, e, e2, midpoints, n_candidates, grid)
        ex, ey = e[edge, 0], e[edge, 1]
        dx = px - (a[edge, 0] + s * ex)
        dy = py - (a[edge, 1] + s * ey)
        missing = dx * fy - dy * fx                    # (p − p*) × f
        cx = missing / e2[edge] * -ey
        cy = missing / e2[edge] * ex
        fix, fiy = (1.0 - s) * fx - cx, (1.0 - s) * fy - cy
        fjx, fjy = s * fx + cx, s * fy + cy
        sx += fix + fjx
        sy += fiy + fjy
        ni, nj = edge_i[edge], edge_j[edge]
        for k in range(m):
            per[r, k] = (modes_n[ni, k, 0] * fix + modes_n[ni, k, 1] * fiy
                         + modes_n[nj, k, 0] * fjx + modes_n[nj, k, 1] * fjy)
            modal[k] += per[r, k]
    cross = 0.0
    if k_n > 1:
        for k in range(m):
            if low[k]:
                sq = 0.0
                for r in range(k_n):
                    sq += per[r, k] * per[r, k]
                cross += 0.5 * (modal[k] * modal[k] - sq)
    return moment, cth * sx - sth * sy, sth * sx + cth * sy, cross


@njit(cache=True)
def sphere_energy(pos, vel, omega, mass, moment, gx, gy):
    ke_t = 0.0
    ke_r = 0.0
    pe = 0.0
    for i in range(pos.shape[0]):
        ke_t += vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1]
        ke_r += omega[i] * omega[i]
        pe += pos[i, 0] * gx + pos[i, 1] * gy
    return 0.5 * mass * ke_t + 0.5 * moment * ke_r, -mass * pe


@njit(cache=True)
def after_step(ids, fb, ai, af, vel, omega, placed_row, placed, new_pos, new_vel, new_omega, points, impulses,
               sphere_of, j_last, modal, cth, sth, load, expected_ids, rows_sorted, order, sphere_row, rotor_row, gx,
               gy, dt, gain, a, e, e2, midpoints, n_candidates, edge_i, edge_j, modes_n, low, grid):
    """One call after pymunk's step: :func:`contacts`, :func:`predict` and, if ``load``, :func:`couple` at the
    rotor angle (cth, sth). Returns (number of rotor contacts, DEM dissipation, rigid rotor work, rotor impulses'
    sum x, y, largest norm, their moment about the pin, the structure's received impulse x, y, cross-term energy);
    number −1, nothing done, when the bodies' ids are not ``expected_ids`` (the rows must be refreshed)."""
    if not same(ids, expected_ids):
        return -1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    n_rot, dissipation, rotor_work, jsx, jsy, jmax = contacts(
        ids, fb, ai, af, rows_sorted, order, sphere_row, vel, omega, gx, gy, dt, placed_row, placed, rotor_row,
        new_pos, new_vel, new_omega, points, impulses, sphere_of)
    predict(j_last, impulses, sphere_of, n_rot, gain)
    moment = sx = sy = cross = 0.0
    if load and n_rot:
        moment, sx, sy, cross = couple_grid(points[:n_rot], impulses[:n_rot], cth, sth, a, e, e2, midpoints,
                                            n_candidates, edge_i, edge_j, modes_n, low, modal, grid)
    return n_rot, dissipation, rotor_work, jsx, jsy, jmax, moment, sx, sy, cross


@njit(cache=True)
def near_and_place(pos, vel, dt, cth, sth, q, v, phi_max, hub_radius, e_r, e_t, mid, half, hw, radius, prev_colour,
                   prev_near, n_colours, p_body, near, colour, have_plan, active, theta, w, modes_n, low_idx, edge_i,
                   edge_j, a, e, e2, midpoints, n_candidates, j_last, correction, offset_factor, lever, gx, gy,
                   min_mobility, out, floats, grid):
    """:func:`near_and_colour`, then, where the spheres' colours and near pieces did not change (the plan's
    ``active`` holds), :func:`place` and the batch setter's records (angle, origin, velocity, ω, force) into
    ``floats``.
    Returns (bad, dirty, placed)."""
    bad, dirty = near_and_colour(pos, vel, dt, cth, sth, q, phi_max, hub_radius, e_r, e_t, mid, half, hw, radius,
                                 prev_colour, prev_near, n_colours, p_body, near, colour)
    if bad >= 0 or dirty or not have_plan:
        return bad, dirty, False
    if active.size:
        place(p_body, active, theta, w, cth, sth, q, v, modes_n, low_idx, edge_i, edge_j, a, e, e2, midpoints,
              n_candidates, j_last, correction, offset_factor, lever, dt, gx, gy, min_mobility, out, grid)
        batch_records(out, floats)
    return bad, dirty, True


SET_RECORD = 8             # floats per proxy in pymunk's batch setter record (two_way._SET_FIELDS)


@njit(cache=True)
def batch_records(out, floats):
    """pymunk's batch setter records (angle, origin x, y, velocity x, y, ω, force x, y) of placed proxies
    (out[:, 4:10], out[:, 15:17])."""
    for r in range(out.shape[0]):
        for c in range(6):
            floats[SET_RECORD * r + c] = out[r, 4 + c]
        floats[SET_RECORD * r + 6] = out[r, 15]
        floats[SET_RECORD * r + 7] = out[r, 16]


# ---- the per-step kernels with their fixed arguments held natively ---------------------------------------------
# Unboxing ~40 arguments costs ~3 µs a call (of an after-step call's ~12); a StructRef holding the fixed ones (a
# tuple, built once by system/step_kernels.hold) unboxes as one object. The kernels stay here, next to the kernels they
# call: numba's cache of a kernel does not notice changes in another module's kernels.
from numba.core import types as _types  # noqa: E402



@njit(cache=True)
def after_step_held(ids, fb, ai, af, vel, omega, proxy_row, slots, placed, new_pos, new_vel, new_omega, points,
                    impulses, sphere_of, j_last, modal, cth, sth, load, held):
    """:func:`after_step` with its fixed arguments (expected_ids ... grid) in ``held`` and the placed proxies' body
    rows ``proxy_row[slots]``."""
    (expected_ids, rows_sorted, order, sphere_row, rotor_row, gx, gy, dt, gain, a, e, e2, midpoints, n_candidates,
     edge_i, edge_j, modes_n, low, grid) = held.args
    placed_row = np.empty(slots.shape[0], dtype=np.int64)
    for k in range(slots.shape[0]):
        placed_row[k] = proxy_row[slots[k]]
    return after_step(ids, fb, ai, af, vel, omega, placed_row, placed, new_pos, new_vel, new_omega, points, impulses,
                      sphere_of, j_last, modal, cth, sth, load, expected_ids, rows_sorted, order, sphere_row,
                      rotor_row, gx, gy, dt, gain, a, e, e2, midpoints, n_candidates, edge_i, edge_j, modes_n, low,
                      grid)


@njit(cache=True)
def near_and_place_held(pos, vel, cth, sth, q, v, prev_colour, prev_near, p_body, near, colour, have_plan, active,
                        theta, w, j_last, out, floats, bodies, setters, data, held):
    """:func:`near_and_place` with its fixed arguments in ``held``: (dt, phi_max, hub_radius, e_r, e_t, mid, half,
    hw, radius, n_colours, modes_n, low_idx, edge_i, edge_j, a, e, e2, midpoints, n_candidates, correction,
    offset_factor, lever, gx, gy, min_mobility, grid). Where it placed and ``setters`` has four addresses, it also sets the
    proxies (C bodies at the addresses ``bodies``) as :func:`set_proxies`."""
    (dt, phi_max, hub_radius, e_r, e_t, mid, half, hw, radius, n_colours, modes_n, low_idx, edge_i, edge_j, a, e, e2,
     midpoints, n_candidates, correction, offset_factor, lever, gx, gy, min_mobility, grid) = held.args
    bad, dirty, placed = near_and_place(pos, vel, dt, cth, sth, q, v, phi_max, hub_radius, e_r, e_t, mid, half, hw,
                                        radius, prev_colour, prev_near, n_colours, p_body, near, colour, have_plan,
                                        active, theta, w, modes_n, low_idx, edge_i, edge_j, a, e, e2, midpoints,
                                        n_candidates, j_last, correction, offset_factor, lever, gx, gy, min_mobility,
                                        out, floats, grid)
    if placed and setters.size == 4:
        set_proxies(bodies, out, setters, data)
    return bad, dirty, placed


# ---- pymunk's C setters, called by address ----------------------------------------------------------------------
# The proxies' mass, moment, centre of gravity and (angle, position, velocity, ω, force) are set per body through the C
# functions pymunk's Body properties and batch setter call (cpBodySetMass, cpBodySetMoment,
# cpBodySetCenterOfGravity, pmSpaceBodySetIteratorFuncBatched), in that order: from Python that is four cffi calls
# per proxy and step. The addresses are arguments (the cache holds no process's address). cpBodySetCenterOfGravity
# takes a cpVect {double x, y} by value, which the x86-64 System V and AArch64 calling conventions pass as two
# doubles; two_way.py calls these only there.
from llvmlite import ir as _ir  # noqa: E402
from numba.core.extending import intrinsic as _intrinsic  # noqa: E402

_I8P = _ir.IntType(8).as_pointer()


@_intrinsic
def _call_pd(typingctx, fn, ptr, x):
    """void fn(void *ptr, double x)"""
    def codegen(context, builder, signature, args):
        fnty = _ir.FunctionType(_ir.VoidType(), [_I8P, _ir.DoubleType()])
        builder.call(builder.inttoptr(args[0], fnty.as_pointer()), [builder.inttoptr(args[1], _I8P), args[2]])
        return context.get_dummy_value()
    return _types.void(fn, ptr, x), codegen


@_intrinsic
def _call_pdd(typingctx, fn, ptr, x, y):
    """void fn(void *ptr, double x, double y)"""
    def codegen(context, builder, signature, args):
        fnty = _ir.FunctionType(_ir.VoidType(), [_I8P, _ir.DoubleType(), _ir.DoubleType()])
        builder.call(builder.inttoptr(args[0], fnty.as_pointer()),
                     [builder.inttoptr(args[1], _I8P), args[2], args[3]])
        return context.get_dummy_value()
    return _types.void(fn, ptr, x, y), codegen


@_intrinsic
def _call_pp(typingctx, fn, ptr, data):
    """void fn(void *ptr, void *data)"""
    def codegen(context, builder, signature, args):
        fnty = _ir.FunctionType(_ir.VoidType(), [_I8P, _I8P])
        builder.call(builder.inttoptr(args[0], fnty.as_pointer()),
                     [builder.inttoptr(args[1], _I8P), builder.inttoptr(args[2], _I8P)])
        return context.get_dummy_value()
    return _types.void(fn, ptr, data), codegen


@njit(cache=True)
def set_proxies(bodies, out, setters, data):
    """Per placed proxy r (C body at address bodies[r]): mass out[r, 0], moment out[r, 1], centre of gravity
    out[r, 2:4], then the batch setter's record (``data``: the pmBatchedData at its record r). ``setters``: the
    addresses of cpBodySetMass, cpBodySetMoment, cpBodySetCenterOfGravity, pmSpaceBodySetIteratorFuncBatched."""
    for r in range(bodies.shape[0]):
        _call_pd(setters[0], bodies[r], out[r, 0])
        _call_pd(setters[1], bodies[r], out[r, 1])
        _call_pdd(setters[2], bodies[r], out[r, 2], out[r, 3])
        _call_pp(setters[3], bodies[r], data)


@_intrinsic
def _call_ppp(typingctx, fn, a, b, c):
    """void fn(void *a, void *b, void *c)"""
    def codegen(context, builder, signature, args):
        fnty = _ir.FunctionType(_ir.VoidType(), [_I8P, _I8P, _I8P])
        builder.call(builder.inttoptr(args[0], fnty.as_pointer()), [builder.inttoptr(x, _I8P) for x in args[1:]])
        return context.get_dummy_value()
    return _types.void(fn, a, b, c), codegen


@_intrinsic
def _load_i32(typingctx, addr):
    """The C int at ``addr``."""
    def codegen(context, builder, signature, args):
        value = builder.load(builder.inttoptr(args[0], _ir.IntType(32).as_pointer()))
        return builder.sext(value, _ir.IntType(64))
    return _types.int64(addr), codegen


@_intrinsic
def _store_i32(typingctx, addr, value):
    """The C int at ``addr`` ← value."""
    def codegen(context, builder, signature, args):
        builder.store(builder.trunc(args[1], _ir.IntType(32)), builder.inttoptr(args[0], _ir.IntType(32).as_pointer()))
        return context.get_dummy_value()
    return _types.void(addr, value), codegen


@_intrinsic
def _load_i64(typingctx, addr):
    """The 64-bit word at ``addr`` (a pointer)."""
    def codegen(context, builder, signature, args):
        return builder.load(builder.inttoptr(args[0], _ir.IntType(64).as_pointer()))
    return _types.int64(addr), codegen


@_intrinsic
def _f64_pointer(typingctx, addr):
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))
    return _types.CPointer(_types.float64)(addr), codegen


@_intrinsic
def _i64_pointer(typingctx, addr):
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))
    return _types.CPointer(_types.int64)(addr), codegen


_ARR = 8        # offset of pmFloatArray / pmIntArray's arr after (int num, int max); checked in two_way.py


@njit(cache=True)
def read_batches(reader):
    """pymunk's batch reads (two_way._BatchReader.read: bodies' id; position, velocity, ω; arbiters' ids, impulse,
    contact points) by address: ``reader`` [space, cpSpaceEachBody, the body getter, its pmBatchedData,
    cpSpaceEachCachedArbiter, the arbiter getter, its pmBatchedData, then the int and float arrays (pmIntArray,
    pmFloatArray) of the bodies and of the arbiters]. Returns views (ids, bodies (n, 5), arbiter ints (k, 3),
    arbiter floats (k, 10)) of pymunk's arrays, valid until the next read."""
    for k in range(7, 11):
        _store_i32(reader[k], 0)
    _call_ppp(reader[1], reader[0], reader[2], reader[3])
    _call_ppp(reader[4], reader[0], reader[5], reader[6])
    nb = _load_i32(reader[7])
    ids = carray(_i64_pointer(_load_i64(reader[7] + _ARR)), nb)
    fb = carray(_f64_pointer(_load_i64(reader[8] + _ARR)), (nb, 5))
    ai = carray(_i64_pointer(_load_i64(reader[9] + _ARR)), (_load_i32(reader[9]) // 3, 3))
    af = carray(_f64_pointer(_load_i64(reader[10] + _ARR)), (_load_i32(reader[10]) // 10, 10))
    return ids, fb, ai, af


@njit(cache=True)
def read_and_after_step(reader, vel, omega, proxy_row, slots, placed, new_pos, new_vel, new_omega, points, impulses,
                        sphere_of, j_last, modal, cth, sth, load, held):
    """:func:`read_batches`, then :func:`after_step_held` on what it read. Number −2, nothing done, when the step
    has more arbiters than ``points`` has rows (their count in the second place: grow the buffers, call again)."""
    ids, fb, ai, af = read_batches(reader)
    if ai.shape[0] > points.shape[0]:
        return -2, float(ai.shape[0]), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    return after_step_held(ids, fb, ai, af, vel, omega, proxy_row, slots, placed, new_pos, new_vel, new_omega, points,
                           impulses, sphere_of, j_last, modal, cth, sth, load, held)
