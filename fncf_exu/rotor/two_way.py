"""The drum with the spheres meeting the deformed rotor (SPEC §13): rigid, one-way or two-way coupling of a
pymunk space with a :class:`~fncf_exu.coupling.modal_structure.ModalStructure`, and the energy books.

* ``rigid``: the kinematic, undeformed rotor of :class:`~fncf_exu.rotor.drum.DrumDEM`; the structure is not loaded.
* ``one-way``: the same kinematic rotor; its contact impulses load the structure as forces over the same step.
* ``two-way`` (dynamic proxy bodies): each step the structure is advanced first; every sphere near the rotor gets
  its own dynamic pymunk body carrying the rotor's convex pieces, placed on the deformed boundary (the local
  translation and rotation of the nearest boundary edge), moving with the boundary velocity there, and with
  mass, lever arm and moment chosen so that it responds at that point like the structure: the 2×2 mobility
  Σ_k φ_k φ_kᵀ over the modes with ω_k·dt ≤ 1 (the frame is pinned and driven: no rigid terms). pymunk's impulse
  on the proxy is then applied to the structure: a velocity jump of those modes, a force over the next step on
  the others. Shape filters let each proxy touch only its own sphere (colours: a sphere's category bit differs
  from every other sphere near the same rotor piece).
"""
import math
import time

import numpy as np
import pymunk
import pymunk.batch as batch

from fncf_exu.coupling.contact_mapping import ContactMapper
from fncf_exu.coupling.energy_audit import EnergyBooks, contact_dissipation, point_velocity
from fncf_exu.errors import SettingsError
from fncf_exu.rotor.drum import (DEFAULT_ITERATIONS, ROTOR, _add_spheres, _add_wall, _new_space, _rotor_shapes)
from fncf_exu.rotor.mesher import paddle_frame

COUPLINGS = ("rigid", "one-way", "two-way")
PROXY_BIT = 1 << 31
WALL_BIT = 1 << 30
FAR_BIT = 1 << 29           # spheres far from the rotor: no proxy listens to it
N_COLOURS = 29
ALL_BITS = 0xFFFFFFFF
LEVER = 0.1                 # proxy lever arm [m]: sphere-impact residual -0.86 % at 0.01 m, +0.14 % at 0.1 m, +0.24 % at 1 m
# Neighbour correction (rotor-drum seed 0, 0.3 s, residual in % of the drive work): none −3.8; offset ½ (energy-exact
# for persistent impulses) with predictor gain 1 / 0.2 / 0.05 / 0.02: −6.3 / −3.0 / −2.4 / −2.6; offset 1 (kinematics-
# exact, settling clean) gain 0.2: unstable at spin-up (−79); offset ¾, gain 0.05: −1.6.
PREDICTOR_GAIN = 0.05       # the predicted impulses: exponential average of the last steps' impulses
OFFSET_FACTOR = 0.75
MIN_MOBILITY = 1e-12        # 1/kg: a proxy of at most 1e12 kg stands in for an immovable point
_BODY_FIELDS = (batch.BodyFields.BODY_ID | batch.BodyFields.POSITION | batch.BodyFields.VELOCITY
                | batch.BodyFields.ANGULAR_VELOCITY)
_ARB_FIELDS = (batch.ArbiterFields.BODY_A_ID | batch.ArbiterFields.BODY_B_ID | batch.ArbiterFields.TOTAL_IMPULSE
               | batch.ArbiterFields.CONTACT_COUNT | batch.ArbiterFields.POINT_A_1 | batch.ArbiterFields.POINT_B_1
               | batch.ArbiterFields.POINT_A_2 | batch.ArbiterFields.POINT_B_2)


def _rot(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


class RotorPieces:
    """Signed distances (body frame) of points to the rotor's convex pieces: the hub circle and the paddle boxes
    of :func:`fncf_exu.rotor.drum._rotor_shapes` (piece 0 the hub, 1.. the paddles)."""

    def __init__(self, geometry):
        self.geometry = g = geometry
        self.n = 1 + g.n_paddles
        self.frames = [paddle_frame(g, k) for k in range(g.n_paddles)]
        self.s0, self.hw = 0.5 * g.junction_radius, 0.5 * g.paddle_width

    def distances(self, p):
        """(k, pieces) signed distances of body-frame points (k, 2)."""
        g = self.geometry
        out = np.empty((p.shape[0], self.n))
        out[:, 0] = np.hypot(p[:, 0], p[:, 1]) - g.hub_radius
        mid, half = 0.5 * (self.s0 + g.paddle_radius), 0.5 * (g.paddle_radius - self.s0)
        for k, (e_r, e_t) in enumerate(self.frames):
            qs = np.abs(p @ e_r - mid) - half
            qt = np.abs(p @ e_t) - self.hw
            out[:, k + 1] = np.hypot(np.maximum(qs, 0), np.maximum(qt, 0)) + np.minimum(np.maximum(qs, qt), 0)
        return out


class CoupledDrum:
    """Spheres (``positions``) in a pymunk space with the rotor of ``structure`` (a ModalStructure of the rotor
    mesh ``mesh``), coupled as ``coupling``. ``wall``: add the drum wall. ``rotor_contact``: (elasticity,
    friction) of the rotor's shapes (pymunk multiplies them with the sphere's); None: as DrumDEM."""

    def __init__(self, settings, structure, mesh, geometry, positions, coupling="two-way", wall=True,
                 iterations=DEFAULT_ITERATIONS, rotor_contact=None, velocities=None, neighbour_correction=True):
        if coupling not in COUPLINGS:
            raise SettingsError(f"unknown coupling {coupling!r}; choose one of {', '.join(COUPLINGS)}")
        if abs(structure.dt - settings.dem_dt) > 1e-12 * settings.dem_dt:
            raise SettingsError(f"the structure steps with the DEM: dt {structure.dt!r} != dem_dt {settings.dem_dt!r}")
        self.settings, self.structure, self.geometry, self.coupling = settings, structure, geometry, coupling
        self.dt = float(settings.dem_dt)
        self.gravity = np.array([0.0, -float(settings.gravity)])
        self.space = space = _new_space(settings, iterations, 1)
        self.rotor_contact = rotor_contact
        self.mapper = ContactMapper(mesh.nodes, mesh.boundary_edges())
        if wall:
            for shape in _add_wall(space, settings):
                shape.filter = pymunk.ShapeFilter(categories=WALL_BIT, mask=ALL_BITS ^ PROXY_BIT)
        self.rotor = None
        if coupling in ("rigid", "one-way"):        # added in DrumDEM's order: the same pymunk run
            self.rotor = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            self.rotor.angle = structure.theta(0.0)
            space.add(self.rotor, *self._shapes(self.rotor))
        self.spheres = _add_spheres(space, settings, np.asarray(positions, float), settings.sphere_radius)
        if velocities is not None:
            for b, v in zip(self.spheres, np.asarray(velocities, float)):
                b.velocity = (float(v[0]), float(v[1]))
        self.sphere_shapes = [next(iter(b.shapes)) for b in self.spheres]
        self._sphere_ids = ids = np.array([b.id for b in self.spheres], dtype=np.int64)
        self._states = None         # the spheres' state after the last step, read in one batch call
        self._sphere_order = np.argsort(ids)
        self._sphere_ids_sorted = ids[self._sphere_order]
        for shape in self.sphere_shapes:
            shape.filter = pymunk.ShapeFilter(categories=FAR_BIT, mask=ALL_BITS)
        self.n = len(self.spheres)
        self.mass, self.moment = settings.sphere_mass, settings.sphere_moment
        self.mapper = ContactMapper(mesh.nodes, mesh.boundary_edges())
        self.pieces = RotorPieces(geometry)
        self.proxies = []                       # [(body, shapes)]
        self._colour = np.full(self.n, -1)
        self._slot_state = []                   # per proxy: (sphere, colour, pieces) of its shape filters
        self._slot_of, self._free = {}, []      # sphere → its proxy slot; free slots
        self.n_steps = 0
        self.books = EnergyBooks()
        self.gravity_gain = 0.0
        self.dem_dissipation = 0.0
        self.rotor_work = 0.0                   # work of the kinematic rotor on the spheres (rigid)
        self.cross_term_energy = 0.0
        self.neighbour_correction = neighbour_correction
        self._j_last = np.zeros((self.n, 2))
        self.wall_time = {"dem": 0.0, "coupling": 0.0, "structure": 0.0}
        self.last = {}
        self._ids = None
        self._record()

    def _shapes(self, body):
        shapes = _rotor_shapes(body, self.geometry, self.settings)
        if self.rotor_contact is not None:
            for shape in shapes:
                shape.elasticity, shape.friction = self.rotor_contact
        return shapes

    # ------------------------------------------------------------------ state

    @property
    def t(self):
        return self.n_steps * self.dt

    def sphere_states(self):
        pos = np.array([tuple(b.position) for b in self.spheres], dtype=float)
        vel = np.array([tuple(b.velocity) for b in self.spheres], dtype=float)
        omega = np.array([b.angular_velocity for b in self.spheres], dtype=float)
        return pos, vel, omega

    def sphere_energy(self, states=None):
        pos, vel, omega = self.sphere_states() if states is None else states
        ke = 0.5 * self.mass * float(np.sum(vel * vel)) + 0.5 * self.moment * float(np.sum(omega * omega))
        pe = -self.mass * float(np.sum(pos @ self.gravity))
        return ke, pe

    def _record(self, states=None):
        s = self.structure
        ke, pe = self.sphere_energy(states)
        loaded = self.coupling != "rigid"
        self.books.record(self.t, s.drive_work if loaded else self.rotor_work, self.gravity_gain, ke, pe,
                          s.kinetic_energy() if loaded else 0.0, s.strain_energy() if loaded else 0.0,
                          self.dem_dissipation, s.damping_dissipation if loaded else 0.0)

    # ------------------------------------------------------------------ proxies

    def _proxy(self, k):
        while len(self.proxies) <= k:
            body = pymunk.Body(1.0, 1.0)
            body.position = (1e3 + len(self.proxies), 1e3)
            shapes = self._shapes(body)
            for shape in shapes:
                shape.filter = pymunk.ShapeFilter(categories=PROXY_BIT, mask=0)
            self.space.add(body, *shapes)
            self.proxies.append((body, shapes))
            self._slot_state.append(None)
            self._ids = None
        return self.proxies[k]

    def _colours(self, near):
        """A category bit per candidate sphere, different from every other sphere near one of its pieces."""
        colour = np.full(self.n, -1)
        used = [set() for _ in range(self.pieces.n)]
        for i in np.flatnonzero(near.any(axis=1)):
            pieces = np.flatnonzero(near[i])
            taken = set().union(*(used[p] for p in pieces))
            c = self._colour[i] if self._colour[i] >= 0 and self._colour[i] not in taken else \
                next((c for c in range(N_COLOURS) if c not in taken), None)
            if c is None:
                raise SettingsError(f"more than {N_COLOURS} spheres near one rotor piece at t = {self.t:.6g} s")
            colour[i] = c
            for p in pieces:
                used[p].add(c)
        return colour

    def _place_proxies(self, pos, vel):
        """Proxies for the spheres near the deformed rotor at the coming contact time (the structure is already
        there); returns [(slot, sphere)] and the proxies' (cog, velocity, ω) just before the impulses."""
        s, dt = self.structure, self.dt
        theta, w = s.theta(), s.theta_dot()
        R = _rot(theta)
        predicted = pos + vel * dt                                  # pymunk moves the spheres first
        p_body = predicted @ R                                      # Rᵀ x, row-wise
        bound = float(np.sum(np.abs(s.q) * self._phi_max)) + 5e-4 + 2 * float(np.max(np.hypot(*vel.T), initial=0)) * dt
        near = self.pieces.distances(p_body) < self.settings.sphere_radius + bound
        colour = self._colours(near)
        for i in np.flatnonzero((colour != self._colour)):
            c = colour[i]
            self.sphere_shapes[i].filter = pymunk.ShapeFilter(categories=FAR_BIT if c < 0 else 1 << int(c),
                                                              mask=ALL_BITS)
        self._colour = colour
        active = np.flatnonzero(colour >= 0)
        placed = []
        if active.size:
            edge, t_edge, p_star = self.mapper.project(p_body[active])
            i_n, j_n = self.mapper.i[edge], self.mapper.j[edge]
            phi = s.point_modes(i_n, j_n, t_edge)                   # (k, m, 2)
            u = np.einsum("kmc,m->kc", phi, s.q)
            du = np.einsum("kmc,m->kc", phi, s.v)
            e = self.mapper.e[edge]
            e2 = self.mapper.e2[edge]
            rel_u = np.einsum("mkc,m->kc", s.modes3[:, j_n, :] - s.modes3[:, i_n, :], s.q)
            rel_v = np.einsum("mkc,m->kc", s.modes3[:, j_n, :] - s.modes3[:, i_n, :], s.v)
            beta = (e[:, 0] * rel_u[:, 1] - e[:, 1] * rel_u[:, 0]) / e2
            beta_dot = (e[:, 0] * rel_v[:, 1] - e[:, 1] * rel_v[:, 0]) / e2
            lam, vec = np.linalg.eigh(s.mobility(phi))               # ascending, body frame
            l1 = np.maximum(lam[:, 0], MIN_MOBILITY)
            l2 = np.maximum(lam[:, 1] - lam[:, 0], MIN_MOBILITY)
            g_dt = self.gravity * dt
            # the other contacts move this one's surface in the same step; separate proxies do not see that. Each
            # proxy moves ½ Σ_j≠i W_ij J_j faster, J_j predicted by the last step's impulses (exact books when the
            # impulses persist: ½ JᵀWJ in total, as one body would take them)
            offset = np.zeros((active.size, 2))
            if self.neighbour_correction and active.size > 1:
                phi_low = phi[:, s.low, :]
                a = np.einsum("kmc,kc->km", phi_low, self._j_last[active] @ R)
                offset = OFFSET_FACTOR * np.einsum("kmc,km->kc", phi_low, a.sum(axis=0) - a) @ R.T
            # all proxies at once (body frame → world by rows @ R.T); same algebra as one at a time
            cog_local = p_star + LEVER * vec[:, :, 0]
            alpha = theta + beta
            ca, sa = np.cos(alpha), np.sin(alpha)
            x_def = p_star + u
            x_star = x_def @ R.T                                     # world contact points on the deformed boundary
            v_star = (w * np.column_stack([-x_def[:, 1], x_def[:, 0]]) + du) @ R.T + offset
            omega_p = w + beta_dot
            d = cog_local - p_star
            r = np.column_stack([ca * d[:, 0] - sa * d[:, 1], sa * d[:, 0] + ca * d[:, 1]])
            cog = x_star + r
            v_cog = v_star + omega_p[:, None] * np.column_stack([-r[:, 1], r[:, 0]])
            v_set = v_cog - g_dt                                     # pymunk adds g·dt before the impulses
            a_set = alpha - omega_p * dt                             # ... and moves first
            c_set = cog - v_set * dt
            cs, ss = np.cos(a_set), np.sin(a_set)
            origin = c_set - np.column_stack([cs * cog_local[:, 0] - ss * cog_local[:, 1],
                                              ss * cog_local[:, 0] + cs * cog_local[:, 1]])
            mass, moment = 1.0 / l1, LEVER * LEVER / l2
            # a sphere keeps its proxy body while it stays near: pymunk then warm-starts the contact as it does
            # against one kinematic rotor (new bodies every step would start every contact cold)
            for i in [i for i in self._slot_of if colour[i] < 0]:
                self._free.append(self._slot_of.pop(i))
            for i in active:
                if int(i) not in self._slot_of:
                    self._free.sort()
                    self._slot_of[int(i)] = self._free.pop(0) if self._free else len(self._slot_of)
            for k, i in enumerate(active):
                n = self._slot_of[int(i)]
                body, shapes = self._proxy(n)
                pieces = tuple(np.flatnonzero(near[i]))
                state = (int(i), int(colour[i]), pieces)
                if self._slot_state[n] != state:
                    for piece, shape in enumerate(shapes):
                        shape.filter = pymunk.ShapeFilter(categories=PROXY_BIT,
                                                          mask=(1 << int(colour[i])) if piece in pieces else 0)
                    self._slot_state[n] = state
                body.mass = float(mass[k])
                body.moment = float(moment[k])
                body.center_of_gravity = (float(cog_local[k, 0]), float(cog_local[k, 1]))
                body.angle = float(a_set[k])
                body.position = (float(origin[k, 0]), float(origin[k, 1]))
                body.velocity = (float(v_set[k, 0]), float(v_set[k, 1]))
                body.angular_velocity = float(omega_p[k])
                placed.append((n, int(i), cog[k], v_cog[k], float(omega_p[k])))
        used = {n for n, *_ in placed}
        for n in range(len(self.proxies)):
            if n not in used and self._slot_state[n] is not None:
                for shape in self.proxies[n][1]:
                    shape.filter = pymunk.ShapeFilter(categories=PROXY_BIT, mask=0)
                self._slot_state[n] = None
        return placed

    @property
    def _phi_max(self):
        if not hasattr(self, "_phi_max_cache"):
            self._phi_max_cache = np.max(np.linalg.norm(self.structure.modes3, axis=2), axis=1)
        return self._phi_max_cache

    # ------------------------------------------------------------------ stepping

    def step(self):
        """One DEM step [t, t + dt]; returns the step's rotor contacts (world points, impulses on the rotor)."""
        s, dt = self.structure, self.dt
        t0 = time.perf_counter()
        pos, vel, omega = self._states if self._states is not None else self.sphere_states()
        placed = []
        if self.coupling == "two-way":
            s.advance()
            t1 = time.perf_counter()
            self.wall_time["structure"] += t1 - t0
            placed = self._place_proxies(pos, vel)
            t0 = time.perf_counter()
            self.wall_time["coupling"] += t0 - t1
        else:
            w_rotor = float(s.drive.angular_velocity(self.t + 0.5 * dt))
            self.rotor.angular_velocity = w_rotor
        self.space.step(dt)
        t1 = time.perf_counter()
        self.wall_time["dem"] += t1 - t0
        self.n_steps += 1
        # the step's contacts and velocities, in one call each
        bodies = batch.Buffer()
        batch.get_space_bodies(self.space, _BODY_FIELDS, bodies)
        ids = np.frombuffer(bodies.int_buf(), dtype=np.int64)
        fb = np.frombuffer(bodies.float_buf(), dtype=float).reshape(ids.size, 5)
        arb = batch.Buffer()
        batch.get_space_arbiters(self.space, _ARB_FIELDS, arb)
        ai = np.frombuffer(arb.int_buf(), dtype=np.int64).reshape(-1, 3)
        af = np.frombuffer(arb.float_buf(), dtype=float).reshape(-1, 10)
        # pymunk lists arbiters in hash order (of ids that differ run to run): sort them by where they are, so
        # every sum over contacts adds in the same order
        arb_order = np.lexsort((af[:, 3], af[:, 2], af[:, 1], af[:, 0]))
        ai, af = ai[arb_order], af[arb_order]
        n_arb = ai.shape[0]
        # per body: cog, velocity and ω before and after the impulses (static body: all zero)
        order = np.argsort(ids)
        sid = ids[order]
        nb = ids.size
        cog = np.zeros((nb, 2)); v0 = np.zeros((nb, 2)); w0 = np.zeros(nb)
        v1, w1 = fb[:, 2:4].copy(), fb[:, 4].copy()
        cog[:] = fb[:, 0:2]
        sphere_rows = np.searchsorted(sid, self._sphere_ids)
        sphere_rows = order[sphere_rows]
        v0[sphere_rows] = vel + self.gravity * dt
        w0[sphere_rows] = omega
        rotor_ids = set()
        if self.rotor is not None:
            r = order[np.searchsorted(sid, self.rotor.id)]
            w0[r] = w1[r]
            rotor_ids.add(self.rotor.id)
        for n, i, c, vc, wp in placed:
            r = order[np.searchsorted(sid, self.proxies[n][0].id)]
            cog[r], v0[r], w0[r] = c, vc, wp
            rotor_ids.add(self.proxies[n][0].id)
        new_states = (fb[sphere_rows, 0:2].copy(), v1[sphere_rows], w1[sphere_rows])
        points = impulses = np.zeros((0, 2))
        if n_arb:
            cnt = ai[:, 2]
            p1 = 0.5 * (af[:, 2:4] + af[:, 4:6])
            p2 = 0.5 * (af[:, 6:8] + af[:, 8:10])
            point = np.where((cnt == 2)[:, None], 0.5 * (p1 + p2), p1)
            keep = cnt > 0
            ra = order[np.searchsorted(sid, ai[:, 0])]
            rb = order[np.searchsorted(sid, ai[:, 1])]
            va0 = point_velocity(v0[ra], w0[ra], cog[ra], point)
            va1 = point_velocity(v1[ra], w1[ra], cog[ra], point)
            vb0 = point_velocity(v0[rb], w0[rb], cog[rb], point)
            vb1 = point_velocity(v1[rb], w1[rb], cog[rb], point)
            J = af[:, 0:2]
            self.dem_dissipation += contact_dissipation(J[keep], point[keep], va0[keep], va1[keep], vb0[keep],
                                                        vb1[keep])
            rid = np.fromiter(rotor_ids, dtype=np.int64, count=len(rotor_ids))
            a_rot, b_rot = np.isin(ai[:, 0], rid), np.isin(ai[:, 1], rid)
            rot = (a_rot | b_rot) & keep
            if rot.any():
                points = point[rot]
                impulses = np.where(a_rot[rot][:, None], J[rot], -J[rot])      # on the rotor
                other = np.where(a_rot[rot], ai[rot, 1], ai[rot, 0])             # the sphere's body id
                new = np.zeros((self.n, 2))
                np.add.at(new, self._sphere_order[np.searchsorted(self._sphere_ids_sorted, other)], impulses)
                self._j_last += PREDICTOR_GAIN * (new - self._j_last)
                if self.coupling == "rigid":
                    v_rot = np.where(a_rot[rot][:, None], va0[rot], vb0[rot])
                    self.rotor_work -= float(np.sum(impulses * v_rot))
            else:
                self._j_last *= 1.0 - PREDICTOR_GAIN
        self._couple(points, impulses)
        self.wall_time["coupling"] += time.perf_counter() - t1
        if self.coupling == "one-way":
            t2 = time.perf_counter()
            s.advance()
            self.wall_time["structure"] += time.perf_counter() - t2
        self.gravity_gain += 0.5 * self.n * self.mass * float(self.gravity @ self.gravity) * dt * dt
        self._states = new_states
        self._record(new_states)
        self.last = {"points": points, "impulses": impulses}
        return points, impulses

    def _couple(self, points, impulses):
        """Rotor contact impulses (world) onto the structure; books the received impulse (world)."""
        s = self.structure
        self.last_structure_impulse = np.zeros(2)
        if self.coupling == "rigid" or not len(points):
            return
        theta = s.theta() if self.coupling == "two-way" else s.theta(self.t)
        R = _rot(theta)
        p_b, j_b = points @ R, impulses @ R
        nodes, nodal = self.mapper.map(p_b, j_b)
        modal = s.modal_impulse(nodes, nodal)
        moment = float(np.sum(points[:, 0] * impulses[:, 1] - points[:, 1] * impulses[:, 0]))
        self.last_structure_impulse = R @ nodal.sum(axis=0)
        if self.coupling == "two-way":
            # separate proxies do not see how one contact moves another: the energy of the cross terms of the
            # low modes' jump is what they miss (diagnostic, SPEC §13's untested "several spheres on one paddle")
            if len(points) > 1:
                per = np.einsum("mkc,kc->km", s.modes3[:, nodes, :], nodal)
                half = per.shape[0] // 2
                a = (per[:half] + per[half:])[:, s.low]
                total = a.sum(axis=0)
                self.cross_term_energy += 0.5 * float(total @ total - np.sum(a * a))
            s.apply_impulse(modal, moment)
        else:
            s.apply_force(modal / self.dt, moment / self.dt)

    def run(self, t_end, every=1, callback=None):
        n_end = int(round(t_end / self.dt))
        while self.n_steps < n_end:
            self.step()
            if callback is not None and self.n_steps % every == 0:
                callback(self)
