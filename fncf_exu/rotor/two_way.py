"""The drum with the spheres meeting the deformed rotor (SPEC §13): rigid, one-way or two-way coupling of a
pymunk space with a modal structure (:class:`~fncf_exu.coupling.fncf_structure.FNCFStructure`, the FNCF body; or
the reference :class:`~fncf_exu.coupling.modal_structure.ModalStructure`), and the energy books.

* ``rigid``: the kinematic, undeformed rotor of :class:`~fncf_exu.rotor.drum.DrumDEM`; the structure is not loaded.
* ``one-way``: the same kinematic rotor; its contact impulses load the structure as forces over the same step.
* ``two-way`` (dynamic proxy bodies): each step the structure is advanced first; every sphere near the rotor gets
  its own dynamic pymunk body carrying the rotor's convex pieces, placed on the deformed boundary (the local
  translation and rotation of the nearest boundary edge), moving with the boundary velocity there, and with
  mass, lever arm and moment chosen so that it responds at that point like the structure: the 2×2 mobility
  Σ_k φ_k φ_kᵀ over the modes with ω_k·dt ≤ 1 (the frame is pinned and driven: no rigid terms). pymunk's impulse
  on the proxy is then applied to the structure: a velocity jump of those modes, a force over the next step on
  the others. Shape filters let each proxy touch only its own sphere (colours: a sphere's category bit differs
  from every other sphere near the same rotor piece). Only a proxy's pieces near its sphere are in the space.

Cost: the per-step geometry and books run in numba kernels (:mod:`fncf_exu.rotor.two_way_kernels`) whose fixed
arguments are held in one StructRef each (unboxing ~40 arguments cost ~3 µs a call); before pymunk's step one
compiled call tests the near pieces, places the proxies and sets them through the C setters pymunk's properties call
(called by address; the Python loop over them where the calling convention is not known to pass a cpVect as two
doubles, and on replans); after it one compiled call reads pymunk's batches (its C iterators, by address) and books
the step. The nearest boundary edge is searched on binned midpoints. The structure is called once to advance, once
for its boundary state and once for the step's impulses (each a compiled call or two:
:class:`~fncf_exu.coupling.fncf_structure.FNCFStructure`).
"""
import math
import platform
import sys
import time

import numpy as np
import pymunk
import pymunk.batch as batch
from pymunk._chipmunk import ffi as _ffi, lib as _lib

from fncf_exu.coupling.contact_mapping import ContactMapper
from fncf_exu.coupling.energy_audit import EnergyBooks
from fncf_exu.errors import SettingsError
from fncf_exu.rotor.drum import (DEFAULT_ITERATIONS, _add_spheres, _add_wall, _new_space, _rotor_shapes)
from fncf_exu.rotor import two_way_kernels as K
from fncf_exu.system.step_kernels import hold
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
_SET_FIELDS = (batch.BodyFields.ANGLE | batch.BodyFields.POSITION | batch.BodyFields.VELOCITY
               | batch.BodyFields.ANGULAR_VELOCITY | batch.BodyFields.FORCE)   # packing order: angle, position, velocity, ω, force
_ARB_FIELDS = (batch.ArbiterFields.BODY_A_ID | batch.ArbiterFields.BODY_B_ID | batch.ArbiterFields.TOTAL_IMPULSE
               | batch.ArbiterFields.CONTACT_COUNT | batch.ArbiterFields.POINT_A_1 | batch.ArbiterFields.POINT_B_1
               | batch.ArbiterFields.POINT_A_2 | batch.ArbiterFields.POINT_B_2)


# pymunk's batch reads by address in the compiled after-step call (two_way_kernels.read_batches), where its arrays
# are laid out as that assumes (int num, int max, then the pointer); else through _BatchReader.read
_COMPILED_READ = all(_ffi.offsetof(t, "num") == 0 and _ffi.offsetof(t, "arr") == K._ARR and _ffi.sizeof("int") == 4
                     and _ffi.sizeof(_ffi.typeof(t).fields[2][1].type.item) == 8 for t in ("pmFloatArray", "pmIntArray"))
# the C setters pymunk's Body properties call (mass, moment, centre of gravity) and its batch setter's, per body
_SETTERS = (_lib.cpBodySetMass, _lib.cpBodySetMoment, _lib.cpBodySetCenterOfGravity, _lib.pmSpaceBodySetIteratorFuncBatched)
# ... and their addresses for the compiled placement (two_way_kernels.set_proxies), where a cpVect argument passes as
# two doubles (x86-64 System V, AArch64); elsewhere none: the Python loop sets them
_C_SIGNATURES = {"cpBodySetMass": "void(*)(struct cpBody *, double)",
                 "cpBodySetMoment": "void(*)(struct cpBody *, double)",
                 "cpBodySetCenterOfGravity": "void(*)(struct cpBody *, struct cpVect)",
                 "pmSpaceBodySetIteratorFuncBatched": "void(*)(struct cpBody *, void *)"}
_C_SETTERS = (np.array([int(_ffi.cast("uintptr_t", _ffi.addressof(_lib, name))) for name in _C_SIGNATURES],
                       dtype=np.int64)
              if sys.platform != "win32" and platform.machine().lower() in ("x86_64", "amd64", "aarch64", "arm64")
              and all(_ffi.typeof(getattr(_lib, k)).cname == v for k, v in _C_SIGNATURES.items())
              and [f.type.cname for _, f in _ffi.typeof("cpVect").fields] == ["double", "double"]
              else np.zeros(0, dtype=np.int64))


class _BatchReader:
    """pymunk.batch.get_space_bodies and get_space_arbiters (bodies: id; position, velocity, ω; arbiters: ids,
    impulse, contact points) without their per-call cffi set-up: the same C iterators, one pmBatchedData each."""

    def __init__(self, space):
        self.space = space._space
        self.bodies, self.arbiters = batch.Buffer(), batch.Buffer()
        self.data = []
        for buf, fields in ((self.bodies, _BODY_FIELDS), (self.arbiters, _ARB_FIELDS)):
            data = _ffi.new("pmBatchedData *")
            data.fields, data.floatArray, data.intArray = fields.value, buf._float_arr, buf._int_arr
            self.data.append(data)
        self.body_fn = _ffi.addressof(_lib, "pmSpaceBodyGetIteratorFuncBatched")
        self.arbiter_fn = _ffi.addressof(_lib, "pmSpaceArbiterIteratorFuncBatched")
        self.arrays = (self.bodies._int_arr, self.bodies._float_arr, self.arbiters._int_arr, self.arbiters._float_arr)
        self.views = [None] * 4             # per array: (its storage, capacity, a numpy view of all of it)
        # the same reads by address, for the compiled after-step call (two_way_kernels.read_batches)
        address = lambda x: int(_ffi.cast("uintptr_t", x))      # noqa: E731
        self.addresses = np.array([address(x) for x in (
            self.space, _ffi.addressof(_lib, "cpSpaceEachBody"), self.body_fn, self.data[0],
            _ffi.addressof(_lib, "cpSpaceEachCachedArbiter"), self.arbiter_fn, self.data[1], *self.arrays)],
            dtype=np.int64)

    def _view(self, k, dtype):
        """The k-th array's filled part, through a view of its whole storage kept until pymunk reallocates it."""
        arr = self.arrays[k]
        view = self.views[k]
        if view is None or view[0] != arr.arr or view[1] != arr.max:
            if not arr.max:
                return np.zeros(0, dtype=dtype)
            view = self.views[k] = (arr.arr, arr.max, np.frombuffer(_ffi.buffer(arr.arr, 8 * arr.max), dtype=dtype))
        return view[2][:arr.num]

    def read(self):
        """(ids, bodies (n, 5), arbiter ints (k, 3), arbiter floats (k, 10)): views of the buffers, valid until
        the next read."""
        bi, bf, ai, af = self.arrays
        bi.num = bf.num = ai.num = af.num = 0
        _lib.cpSpaceEachBody(self.space, self.body_fn, self.data[0])
        _lib.cpSpaceEachCachedArbiter(self.space, self.arbiter_fn, self.data[1])
        ids = self._view(0, np.int64)
        return (ids, self._view(1, float).reshape(ids.size, 5), self._view(2, np.int64).reshape(-1, 3),
                self._view(3, float).reshape(-1, 10))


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
    """Spheres (``positions``) in a pymunk space with the rotor of ``structure`` (an FNCFStructure or ModalStructure of
    the rotor mesh ``mesh``), coupled as ``coupling``. ``wall``: add the drum wall. ``rotor_contact``: (elasticity,
    friction) of the rotor's shapes (pymunk multiplies them with the sphere's); None: as DrumDEM."""

    def __init__(self, settings, structure, mesh, geometry, positions, coupling="two-way", wall=True,
                 iterations=DEFAULT_ITERATIONS, rotor_contact=None, velocities=None, neighbour_correction=True,
                 books_every=1):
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
        self._states = None         # the spheres' state after the last step, read in one batch call
        for shape in self.sphere_shapes:
            shape.filter = pymunk.ShapeFilter(categories=FAR_BIT, mask=ALL_BITS)
        self.n = len(self.spheres)
        self.mass, self.moment = settings.sphere_mass, settings.sphere_moment
        self.pieces = RotorPieces(geometry)
        self.proxies = []                       # [(body, shapes)]
        self._colour = np.full(self.n, -1)
        self._slot_state = []                   # per proxy: (sphere, colour, pieces) of its shape filters
        # a proxy's pieces far from its sphere leave the space (pymunk would update and query them every step)
        self._in_space = []                     # per proxy and piece: the shape is in the space
        self._slot_of, self._free = {}, []      # sphere → its proxy slot; free slots
        self.n_steps = 0
        self.books = EnergyBooks()
        self.gravity_gain = 0.0
        self.dem_dissipation = 0.0
        self.rotor_work = 0.0                   # work of the kinematic rotor on the spheres (rigid)
        self.cross_term_energy = 0.0
        self.neighbour_correction = neighbour_correction
        self._j_last = np.zeros((self.n, 2))
        if int(books_every) != books_every or books_every < 1:
            raise SettingsError(f"books_every must be an integer >= 1, got {books_every!r}")
        # the books' record interval in steps: their sums run every step; a record costs the structure's energies
        self.books_every = int(books_every)
        self.proxy_steps = 0                     # Σ over steps of the placed proxies (their mean: / n_steps)
        # buffers reused every step
        self._geometry_arrays()
        self._p_body = np.empty((self.n, 2))
        self._near = np.zeros((self.n, self.pieces.n), dtype=np.bool_)
        self._near_new = np.zeros((self.n, self.pieces.n), dtype=np.bool_)
        self._plan = None
        self._colour_new = np.full(self.n, -1)
        self._place_out = np.empty((self.n, 17))
        self._no_rows, self._no_placed = np.zeros(0, dtype=np.int64), np.zeros((0, 5))
        self._no_contacts = np.zeros((0, 2))
        self._points, self._impulses = np.empty((64, 2)), np.empty((64, 2))
        self._sphere_of = np.empty(64, dtype=np.int64)
        self._states_next = (np.empty((self.n, 2)), np.empty((self.n, 2)), np.empty(self.n))
        self._reader = _BatchReader(space)
        self._set_data = None                   # the proxies' batch record (see _setter)
        self._ids_n = -1
        self._after_args = None                 # the after-step kernel's fixed arguments
        g2 = float(self.gravity @ self.gravity)
        self._gravity_step = 0.5 * self.n * self.mass * g2 * self.dt * self.dt
        # seconds: dem = pymunk's step; structure = its advance and impulses; coupling = proxies (placement) +
        # contacts (reading the step, onto the structure) + books (the energy record)
        self.wall_time = {"dem": 0.0, "coupling": 0.0, "structure": 0.0, "proxies": 0.0, "contacts": 0.0,
                          "books": 0.0}
        self.last = {}
        self._ids = None
        self._record()
        self._warm_up()

    def _warm_up(self):
        """Load the step's compiled calls (numba's cache) outside any timed loop, on copies: the near test with no
        plan (it stops before placing), the after-step kernel with other body ids (it stops before anything)."""
        m, n = self._low.size, self.n
        q = np.zeros(m)
        near, colour = self._near_new.copy(), self._colour_new.copy()
        K.place(self._p_body.copy(), self._no_rows, 0.0, 0.0, 1.0, 0.0, q, q, *self._place_args, self._j_last.copy(),
                self.neighbour_correction, OFFSET_FACTOR, LEVER, self.dt, *self._g, MIN_MOBILITY, self._place_out[:0],
                self._grid)
        K.batch_records(self._place_out[:0], self._setter(1)[1])
        K.near_and_place_held(np.zeros((n, 2)), np.zeros((n, 2)), 1.0, 0.0, q, q, self._colour.copy(),
                              self._near.copy(), self._p_body.copy(), near, colour, False, self._no_rows, 0.0, 0.0,
                              self._j_last.copy(), self._place_out[:0], self._setter(1)[1], self._no_rows,
                              _C_SETTERS, 0, self._near_held())
        self._refresh_rows()
        # other expected body ids: the call reads pymunk's batches (read-only) and stops before anything else
        other_ids = np.zeros(self._ids.size + 1, dtype=np.int64)
        held = hold((other_ids,) + self._after_tuple()[1:])
        for placed in (self._no_placed, self._place_out[:2, 10:15]):     # none placed, and a slice of the placed
            args = (np.zeros((n, 2)), np.zeros(n), self._proxy_row, self._no_rows, placed,
                    *(x.copy() for x in self._states_next), self._points.copy(), self._impulses.copy(),
                    self._sphere_of.copy(), self._j_last.copy(), np.empty(m), 1.0, 0.0, self.coupling != "rigid", held)
            if _COMPILED_READ:
                K.read_and_after_step(self._reader.addresses, *args)
            else:
                K.after_step_held(other_ids, np.zeros((0, 5)), np.zeros((0, 3), np.int64), np.zeros((0, 10)),
                                  *args)

    def _after_tuple(self):
        """The after-step kernel's fixed arguments (body rows, gravity, the boundary and its mode shapes)."""
        return (self._ids, self._ids_sorted, self._ids_order, self._sphere_row, self._rotor_row,
                float(self.gravity[0]), float(self.gravity[1]), self.dt, PREDICTOR_GAIN, *self._edge,
                *self._edge_ends, self._modes_n, self._low, self._grid)

    def _after_held(self):
        """:meth:`_after_tuple`, held (rebuilt with the body rows or the geometry)."""
        if self._after_args is None:
            self._after_args = hold(self._after_tuple())
        return self._after_args

    def _near_held(self):
        """near_and_place's fixed arguments, held (rebuilt with the geometry or the neighbour correction)."""
        correction = bool(self.neighbour_correction)
        if self._near_hold is None or self._near_hold[0] != correction:
            self._near_hold = (correction, hold((self.dt, *self._near_args, N_COLOURS, *self._place_args,
                                                   correction, OFFSET_FACTOR, LEVER, *self._g, MIN_MOBILITY,
                                                   self._grid)))
        return self._near_hold[1]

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
        if self._states is not None:         # read with the last step's contacts (pymunk's batch)
            return tuple(x.copy() for x in self._states)
        pos = np.array([tuple(b.position) for b in self.spheres], dtype=float)
        vel = np.array([tuple(b.velocity) for b in self.spheres], dtype=float)
        omega = np.array([b.angular_velocity for b in self.spheres], dtype=float)
        return pos, vel, omega

    def sphere_energy(self, states=None):
        pos, vel, omega = self.sphere_states() if states is None else states
        return K.sphere_energy(np.ascontiguousarray(pos, dtype=float), np.ascontiguousarray(vel, dtype=float),
                               np.ascontiguousarray(omega, dtype=float), float(self.mass), float(self.moment),
                               float(self.gravity[0]), float(self.gravity[1]))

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
            self.space.add(body)
            self.proxies.append((body, shapes))
            self._in_space.append([False] * len(shapes))
            self._slot_state.append(None)
            self._ids = None
        return self.proxies[k]

    def _geometry_arrays(self):
        """Contiguous copies of what the kernels read from the structure and the mapper (the structure's mode
        shapes are fixed over a run; re-read if it swaps them)."""
        s, mp = self.structure, self.mapper
        self._after_args = self._near_hold = None
        self._modes_src = s.modes3
        # the boundary nodes' mode shapes only, (boundary nodes, m, 2), and the edges' ends renumbered into them:
        # the kernels read these every step (a sixth of all nodes' shapes: they stay in cache)
        nodes, ends = np.unique(np.concatenate([mp.i, mp.j]), return_inverse=True)
        self._modes_n = np.ascontiguousarray(np.transpose(s.modes3[:, nodes, :], (1, 0, 2)))
        self._edge_ends = (np.ascontiguousarray(ends[:mp.i.size], dtype=np.int64),
                           np.ascontiguousarray(ends[mp.i.size:], dtype=np.int64))
        self._low = np.ascontiguousarray(s.low, dtype=np.bool_)
        self._low_idx = np.flatnonzero(self._low)
        self._phi_max = np.max(np.linalg.norm(s.modes3, axis=2), axis=1)
        self._edge = (np.ascontiguousarray(mp.a), np.ascontiguousarray(mp.e), np.ascontiguousarray(mp.e2),
                      np.ascontiguousarray(mp.a + 0.5 * mp.e), mp._candidates)
        pc, g = self.pieces, self.geometry
        self._frames = (np.array([f[0] for f in pc.frames], float).reshape(-1, 2),
                        np.array([f[1] for f in pc.frames], float).reshape(-1, 2))
        # the kernels' fixed arguments
        self._near_args = (self._phi_max, float(g.hub_radius), *self._frames, 0.5 * (pc.s0 + g.paddle_radius),
                           0.5 * (g.paddle_radius - pc.s0), float(pc.hw), float(self.settings.sphere_radius))
        self._place_args = (self._modes_n, self._low_idx, *self._edge_ends, *self._edge)
        self._g = (float(self.gravity[0]), float(self.gravity[1]))
        self._grid = K.edge_grid(self._edge[3])             # the nearest-edge search's bins

    def _place_proxies(self, pos, vel):
        """Proxies for the spheres near the deformed rotor at the coming contact time (the structure is already
        there); returns the proxies' slots and (cog, velocity, ω) just before the impulses, (k, 5)."""
        s, dt = self.structure, self.dt
        if s.modes3 is not self._modes_src:
            self._geometry_arrays()
        if hasattr(s, "boundary_state"):
            theta, w, q, v = s.boundary_state()
        else:
            theta, w = s.theta(), s.theta_dot()
            q, v = np.ascontiguousarray(s.q, dtype=float), np.ascontiguousarray(s.v, dtype=float)
        cth, sth = math.cos(theta), math.sin(theta)
        near, colour = self._near_new, self._colour_new
        plan = self._plan
        active = plan[0] if plan is not None else self._no_rows
        out = self._place_out[:active.size]
        data, floats = self._setter(active.size)
        # one compiled call while the plan holds: near pieces and colours, then the placement
        data.floatArray.num = 0
        bad, dirty, placed = K.near_and_place_held(pos, vel, cth, sth, q, v, self._colour, self._near, self._p_body,
                                                   near, colour, plan is not None, active, theta, w, self._j_last,
                                                   out, floats, plan[3] if plan is not None else self._no_rows,
                                                   _C_SETTERS, self._set_data[3], self._near_held())
        if bad >= 0:
            raise SettingsError(f"more than {N_COLOURS} spheres near one rotor piece at t = {self.t:.6g} s")
        if not placed:
            self._replan(colour, near)
        self._colour, self._colour_new = colour, self._colour
        self._near, self._near_new = near, self._near
        active, bodies, slots, _ = self._plan
        self.proxy_steps += active.size
        if not active.size:
            return self._no_rows, self._no_placed
        if not placed:
            out = self._place_out[:active.size]
            K.place(self._p_body, active, theta, w, cth, sth, q, v, *self._place_args, self._j_last,
                    self.neighbour_correction, OFFSET_FACTOR, LEVER, dt, *self._g, MIN_MOBILITY, out, self._grid)
            data, floats = self._setter(active.size)
            K.batch_records(out, floats)
        if not placed or not _C_SETTERS.size:
            # the setters' own C calls, in their order, without pymunk's Python wrappers: mass, moment, cog, then
            # angle, position, velocity, ω and force in one call of pymunk's batch setter (the same setters in this order)
            # per body (where the compiled call placed, it called these)
            set_mass, set_moment, set_cog, set_batch = _SETTERS
            data.floatArray.num = 0
            for cp, (mass, moment, cx, cy) in zip(bodies, out[:, :4].tolist()):
                set_mass(cp, mass)
                set_moment(cp, moment)
                set_cog(cp, (cx, cy))
                set_batch(cp, data)
        return slots, out[:, 10:15]

    def _setter(self, k):
        """pymunk's batch record (angle, position, velocity, ω, force) for k bodies, and a float view of its array."""
        if self._set_data is None or self._set_data[2] < k:
            n = max(2 * k, 16)
            arr, values = _ffi.new("pmFloatArray *"), _ffi.new("cpFloat[]", K.SET_RECORD * n)
            arr.num, arr.max, arr.arr = 0, K.SET_RECORD * n, values
            data = _ffi.new("pmBatchedData *")
            data.fields, data.floatArray, data.intArray = _SET_FIELDS.value, arr, _ffi.NULL
            self._set_data = ((data, arr, values), np.frombuffer(_ffi.buffer(values), dtype=float), n,
                              int(_ffi.cast("uintptr_t", data)))
        return self._set_data[0][0], self._set_data[1]

    def _replan(self, colour, near):
        """Shape filters and proxy slots after a sphere's colour or near pieces changed: the plan (active spheres,
        their proxies' C bodies, their body rows)."""
        for i in np.flatnonzero(colour != self._colour):
            c = colour[i]
            self.sphere_shapes[i].filter = pymunk.ShapeFilter(categories=FAR_BIT if c < 0 else 1 << int(c),
                                                              mask=ALL_BITS)
        active = np.flatnonzero(colour >= 0)
        # a sphere keeps its proxy body while it stays near: pymunk then warm-starts the contact as it does
        # against one kinematic rotor (new bodies every step would start every contact cold)
        for i in [i for i in self._slot_of if colour[i] < 0]:
            self._free.append(self._slot_of.pop(i))
        slots = []
        for i in active.tolist():
            n = self._slot_of.get(i)
            if n is None:
                self._free.sort()
                n = self._slot_of[i] = self._free.pop(0) if self._free else len(self._slot_of)
            slots.append(n)
        used = set(slots)
        for n in range(len(self.proxies)):
            if n not in used and self._slot_state[n] is not None:
                for piece in range(len(self.proxies[n][1])):
                    self._piece_filter(n, piece, 0)
                self._slot_state[n] = None
        bodies = []
        for i, n in zip(active.tolist(), slots):
            body, shapes = self._proxy(n)
            state = (i, int(colour[i]), near[i].tobytes())
            if self._slot_state[n] != state:
                for piece in range(len(shapes)):
                    self._piece_filter(n, piece, (1 << int(colour[i])) if near[i, piece] else 0)
                self._slot_state[n] = state
            bodies.append(body._body)
        self._refresh_rows()
        addresses = np.array([int(_ffi.cast("uintptr_t", b)) for b in bodies], dtype=np.int64)
        self._plan = (active, bodies, np.array(slots, dtype=np.int64), addresses)

    def _piece_filter(self, n, piece, mask):
        """Proxy n's piece listens to the spheres of ``mask``; with none it leaves the space."""
        shape = self.proxies[n][1][piece]
        if mask:
            shape.filter = pymunk.ShapeFilter(categories=PROXY_BIT, mask=mask)
        if bool(mask) != self._in_space[n][piece]:
            (self.space.add if mask else self.space.remove)(shape)
            self._in_space[n][piece] = bool(mask)

    def _refresh_rows(self):
        """Body rows of pymunk's batch order (fixed while no body is added)."""
        if self._ids is not None and self._ids_n == len(self.proxies):
            return
        buf = batch.Buffer()
        batch.get_space_bodies(self.space, batch.BodyFields.BODY_ID, buf)
        ids = np.frombuffer(buf.int_buf(), dtype=np.int64).copy()
        row = {int(x): r for r, x in enumerate(ids)}
        self._ids, self._ids_n = ids, len(self.proxies)
        self._ids_order = np.argsort(ids)
        self._ids_sorted = np.ascontiguousarray(ids[self._ids_order])
        self._sphere_row = np.array([row[b.id] for b in self.spheres], dtype=np.int64)
        self._proxy_row = np.array([row[b.id] for b, _ in self.proxies], dtype=np.int64)
        self._rotor_row = row[self.rotor.id] if self.rotor is not None else -1
        self._after_args = None

    # ------------------------------------------------------------------ stepping

    def step(self):
        """One DEM step [t, t + dt]; returns the step's rotor contacts (world points, impulses on the rotor)."""
        s, dt, wt, clock = self.structure, self.dt, self.wall_time, time.perf_counter
        t0 = clock()
        if self._states is None:
            self._states = tuple(np.ascontiguousarray(x) for x in self.sphere_states())
        pos, vel, omega = self._states
        slots, placed = self._no_rows, self._no_placed
        if self.coupling == "two-way":
            s.advance()
            t1 = clock()
            wt["structure"] += t1 - t0
            slots, placed = self._place_proxies(pos, vel)
            t0 = clock()
            wt["proxies"] += t0 - t1
        else:
            w_rotor = float(s.drive.angular_velocity(self.t + 0.5 * dt))
            self.rotor.angular_velocity = w_rotor
        self.space.step(dt)
        t1 = clock()
        wt["dem"] += t1 - t0
        self.n_steps += 1
        # the step's contacts and velocities: pymunk's batch reads and the after-step kernel in one compiled call
        if self._ids is None or self._ids_n != len(self.proxies):
            self._refresh_rows()
        load = self.coupling != "rigid"
        if load and s.modes3 is not self._modes_src:
            self._geometry_arrays()
        theta = s.theta() if self.coupling == "two-way" else s.theta(self.t) if load else 0.0
        modal = np.empty(self._low.size)
        cth, sth = math.cos(theta), math.sin(theta)
        while True:                         # (again where pymunk's body order changed or the buffers are short)
            if _COMPILED_READ:
                n_rot, dissipation, rotor_work, jsx, jsy, jmax, moment, sx, sy, cross = K.read_and_after_step(
                    self._reader.addresses, vel, omega, self._proxy_row, slots, placed, *self._states_next,
                    self._points, self._impulses, self._sphere_of, self._j_last, modal, cth, sth, load,
                    self._after_held())
            else:
                ids, fb, ai, af = self._reader.read()
                n_rot = -2 if ai.shape[0] > self._points.shape[0] else 0
                dissipation = float(ai.shape[0])
                if n_rot == 0:
                    n_rot, dissipation, rotor_work, jsx, jsy, jmax, moment, sx, sy, cross = K.after_step_held(
                        ids, fb, ai, af, vel, omega, self._proxy_row, slots, placed, *self._states_next,
                        self._points, self._impulses, self._sphere_of, self._j_last, modal, cth, sth, load,
                        self._after_held())
            if n_rot >= 0:
                break
            if n_rot == -2:                 # more arbiters than the buffers have rows
                n_arb = int(dissipation)
                self._points, self._impulses = np.empty((2 * n_arb, 2)), np.empty((2 * n_arb, 2))
                self._sphere_of = np.empty(2 * n_arb, dtype=np.int64)
                continue
            self._ids = None
            self._refresh_rows()
        points, impulses = self._points, self._impulses
        self.dem_dissipation += dissipation
        t_impulse = 0.0
        self.last_structure_impulse = np.zeros(2)
        if n_rot:
            points, impulses = points[:n_rot].copy(), impulses[:n_rot].copy()
            if not load:
                self.rotor_work += rotor_work
            else:
                self.last_structure_impulse = np.array([sx, sy])
                t_impulse = clock()
                if self.coupling == "two-way":
                    # separate proxies do not see how one contact moves another: the energy of the cross terms of
                    # the low modes' jump is what they miss (diagnostic, SPEC §13's "several spheres on one paddle")
                    self.cross_term_energy += cross
                    s.apply_impulse(modal, moment)
                else:
                    s.apply_force(modal / dt, moment / dt)
                t_impulse = clock() - t_impulse
        else:
            points = impulses = self._no_contacts
        t2 = clock()
        wt["contacts"] += t2 - t1 - t_impulse
        wt["structure"] += t_impulse
        if self.coupling == "one-way":
            s.advance()
            t3 = clock()
            wt["structure"] += t3 - t2
            t2 = t3
        self.gravity_gain += self._gravity_step
        self._states, self._states_next = self._states_next, self._states
        if self.n_steps % self.books_every == 0:
            self._record(self._states)
        # the step's rotor contacts; their impulses' sum and largest norm (world, on the rotor)
        self.last = {"points": points, "impulses": impulses, "impulse_sum": (jsx, jsy), "impulse_peak": jmax}
        wt["books"] += clock() - t2
        wt["coupling"] = wt["proxies"] + wt["contacts"] + wt["books"]
        return points, impulses

    def run(self, t_end, every=1, callback=None):
        n_end = int(round(t_end / self.dt))
        while self.n_steps < n_end:
            self.step()
            if callback is not None and self.n_steps % every == 0:
                callback(self)
        if self.books.t and self.books.t[-1] != self.t:
            self._record(self._states)             # the books end where the run ends
