"""DEM loading of the rotor by steel spheres in a drum, with pymunk (SPEC §1, §6).

The rotor is a kinematic pymunk body driven through its angular velocity; the
contact impulses on it are read in post-solve callbacks, one entry per contact.
Units are SI (pymunk's model units are metres here, hence the small slop).
"""
import math
import time
from dataclasses import dataclass, fields

import numpy as np
import pymunk

from fncf_exu.errors import SettingsError
from fncf_exu.rotor.drive import RotorDrive
from fncf_exu.rotor.mesher import RotorGeometry, paddle_frame

SPHERE, ROTOR, WALL = 1, 2, 3          # pymunk collision types

# Measured from 10 states of the default case at 100 rpm, each run cold for 2 ms and
# compared with 400 iterations: the rotor's torque impulse errs by 2.5 % (median) /
# 14 % (max) at 10 iterations, 0.1 % / 8 % at 30, 0.02 % / 0.8 % at 50 and
# 2e-7 / 0.06 % at 100; 50 costs ~15 % more per step than 30.
DEFAULT_ITERATIONS = 50
WALL_SEGMENTS = 256
WALL_THICKNESS = 0.01                   # segment radius: a sphere moves < 1 mm per step
PRESETTLE_TIME, PRESETTLE_DT = 0.3, 2e-4    # throwaway fall of the initial lattice
PRESETTLE_DAMPING = 0.05                # velocity kept per second during that fall
PRESETTLE_INFLATION = 0.01              # relative radius increase during that fall


@dataclass
class DrumSettings:
    """The drum, its spheres and the DEM step (SPEC §1, §6). SI units."""
    drum_radius: float = 0.15
    n_spheres: int = 72
    sphere_radius: float = 0.010
    sphere_density: float = 7850.0
    restitution: float = 0.5
    friction: float = 0.5
    gravity: float = 9.81              # acts in -y
    dem_dt: float = 1e-4
    collision_slop: float = 1e-5
    seed: int = 0

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise SettingsError(f"DrumSettings.{f.name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise SettingsError(f"DrumSettings.{f.name} must be finite, got {value!r}")
        for name in ("drum_radius", "sphere_radius", "sphere_density", "dem_dt"):
            if getattr(self, name) <= 0:
                raise SettingsError(f"DrumSettings.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("n_spheres", "seed"):
            value = getattr(self, name)
            if int(value) != value or value < (1 if name == "n_spheres" else 0):
                raise SettingsError(f"DrumSettings.{name} must be an integer >= "
                                    f"{1 if name == 'n_spheres' else 0}, got {value!r}")
        if not 0 <= self.restitution <= 1:
            raise SettingsError(f"DrumSettings.restitution must lie in [0, 1], got {self.restitution!r}")
        for name in ("friction", "gravity", "collision_slop"):
            if getattr(self, name) < 0:
                raise SettingsError(f"DrumSettings.{name} must be >= 0, got {getattr(self, name)!r}")
        if self.collision_slop >= 0.1 * self.sphere_radius:
            raise SettingsError(f"DrumSettings.collision_slop {self.collision_slop!r} must be well below "
                                f"the sphere radius {self.sphere_radius!r} (< 10 %)")
        if 2 * self.sphere_radius >= self.drum_radius:
            raise SettingsError(f"DrumSettings.sphere_radius {self.sphere_radius!r} does not fit in "
                                f"drum_radius {self.drum_radius!r}")

    @property
    def sphere_mass(self):
        return self.sphere_density * 4.0 / 3.0 * math.pi * self.sphere_radius ** 3

    @property
    def sphere_moment(self):
        return 0.4 * self.sphere_mass * self.sphere_radius ** 2


@dataclass(frozen=True, eq=False)
class DEMStepResult:
    """Contact impulses of one DEM step ending at ``t``. Force = impulse / dt."""
    t: float
    dt: float
    rotor_points: np.ndarray      # (k, 2) world contact points
    rotor_impulses: np.ndarray    # (k, 2) world impulses on the rotor
    wall_impulse: np.ndarray      # (2,) total impulse on the drum wall
    n_rotor_contacts: int
    n_wall_contacts: int

    @property
    def rotor_forces(self):
        return self.rotor_impulses / self.dt

    @property
    def rotor_torque(self):
        """z moment about the origin of the contact forces on the rotor."""
        p, f = self.rotor_points, self.rotor_forces
        return float(np.sum(p[:, 0] * f[:, 1] - p[:, 1] * f[:, 0]))


def to_body_frame(points, vectors, angle):
    """World points and vectors (k, 2) expressed in the rotor frame at ``angle``.

    The rotor's reference point is the origin, so points and vectors rotate alike.
    """
    c, s = math.cos(angle), math.sin(angle)
    rot_t = np.array([[c, s], [-s, c]])           # R(angle)^T
    return np.asarray(points, float) @ rot_t.T, np.asarray(vectors, float) @ rot_t.T


def lattice_sphere_positions(settings, geometry):
    """Reproducible, non-overlapping sphere centres filling the drum from the bottom.

    A hexagonal lattice with a 5 % gap, shifted and jittered by ``settings.seed``;
    the lowest valid sites are taken.
    """
    r, big_r = settings.sphere_radius, settings.drum_radius
    rng = np.random.default_rng(int(settings.seed))
    spacing = 2.1 * r
    jitter = 0.4 * (spacing - 2 * r)              # < half the gap: no overlap
    margin = jitter + 0.01 * r
    dy = spacing * math.sqrt(3) / 2
    offset = rng.uniform(0, 1, 2) * (spacing, 2 * dy)
    ny = int(big_r / dy) + 2
    nx = int(big_r / spacing) + 2
    j, i = np.meshgrid(np.arange(-ny, ny + 1), np.arange(-nx, nx + 1), indexing="ij")
    sites = np.column_stack([(i + 0.5 * (j % 2)).ravel() * spacing, j.ravel() * dy]) + offset
    inside = np.hypot(sites[:, 0], sites[:, 1]) <= big_r - r - margin
    clear = geometry.signed_distance(sites) >= r + margin
    sites = sites[inside & clear]
    n = int(settings.n_spheres)
    if len(sites) < n:
        raise SettingsError(f"n_spheres {n!r} of radius {r!r} do not fit in the drum of radius "
                            f"{big_r!r} around the rotor (room for {len(sites)})")
    order = np.lexsort((sites[:, 0], sites[:, 1]))
    chosen = sites[order[:n]]
    angle = rng.uniform(0, 2 * np.pi, n)
    radius = jitter * np.sqrt(rng.uniform(0, 1, n))
    return chosen + radius[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])


def initial_sphere_positions(settings, geometry):
    """The seeded lattice, let fall into a pile in a throwaway, damped space.

    A lattice alone slides along the 45° paddles for ~0.2 s; the pile is nearly at
    rest, so the real run settles within a few ms. Spheres are inflated during the
    fall so the returned arrangement keeps a small gap at the true radius.
    """
    r = settings.sphere_radius
    space = _new_space(settings, iterations=10, collision_persistence=3)
    space.damping = PRESETTLE_DAMPING
    _add_wall(space, settings)
    rotor = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
    space.add(rotor, *_rotor_shapes(rotor, geometry, settings))
    bodies = _add_spheres(space, settings, lattice_sphere_positions(settings, geometry),
                          radius=r * (1 + PRESETTLE_INFLATION))
    for _ in range(int(round(PRESETTLE_TIME / PRESETTLE_DT))):
        space.step(PRESETTLE_DT)
    return np.array([tuple(b.position) for b in bodies], dtype=float)


def _new_space(settings, iterations, collision_persistence):
    space = pymunk.Space(threaded=False)       # the threaded space is not deterministic
    space.gravity = (0.0, -float(settings.gravity))
    space.iterations = int(iterations)
    space.collision_persistence = int(collision_persistence)
    space.collision_slop = float(settings.collision_slop)
    return space


def _set_contact(shape, collision_type, settings):
    shape.collision_type = collision_type
    shape.elasticity = settings.restitution
    shape.friction = settings.friction


def _add_wall(space, settings):
    """Segment ring; the inner surface averages drum_radius over each chord."""
    n = WALL_SEGMENTS
    chord_mean = 0.5 * (1 + math.cos(math.pi / n))
    centre_r = (settings.drum_radius + WALL_THICKNESS) / chord_mean
    a = 2 * np.pi * np.arange(n + 1) / n
    ring = centre_r * np.column_stack([np.cos(a), np.sin(a)])
    shapes = [pymunk.Segment(space.static_body, tuple(ring[k]), tuple(ring[k + 1]), WALL_THICKNESS)
              for k in range(n)]
    for shape in shapes:
        _set_contact(shape, WALL, settings)
    space.add(*shapes)
    return shapes


def _rotor_shapes(body, geometry, settings):
    """Exact convex cover of the FE outline: the hub circle and one box per paddle."""
    shapes = [pymunk.Circle(body, geometry.hub_radius)]
    hw = 0.5 * geometry.paddle_width
    s0 = 0.5 * geometry.junction_radius        # inside the hub, so no step at the junction
    for k in range(geometry.n_paddles):
        e_r, e_t = paddle_frame(geometry, k)
        corners = [s * e_r + t * e_t for s, t in
                   ((s0, -hw), (geometry.paddle_radius, -hw), (geometry.paddle_radius, hw), (s0, hw))]
        shapes.append(pymunk.Poly(body, [tuple(map(float, c)) for c in corners]))
    for shape in shapes:
        _set_contact(shape, ROTOR, settings)
    return shapes


def _add_spheres(space, settings, positions, radius):
    bodies = []
    for p in positions:
        body = pymunk.Body(settings.sphere_mass, settings.sphere_moment)
        body.position = (float(p[0]), float(p[1]))
        shape = pymunk.Circle(body, radius)
        _set_contact(shape, SPHERE, settings)
        space.add(body, shape)
        bodies.append(body)
    return bodies


class DrumDEM:
    """72 spheres, a kinematic rotor and a drum wall in a single-threaded pymunk space.

    ``collision_persistence`` exists to show why it must be 1 (SPEC §6); keep the default.
    The rotor angle matches ``drive.angle`` to round-off when the drive's kinks fall on
    step boundaries (0.2 s and 0.3 s for dt = 1e-4).
    """

    def __init__(self, settings=None, geometry=RotorGeometry(), drive=RotorDrive(), *,
                 iterations=DEFAULT_ITERATIONS, collision_persistence=1, contacts="all"):
        self.settings = settings = DrumSettings() if settings is None else settings
        settings.__post_init__()               # the dataclass is mutable: check again
        self.geometry, self.drive = geometry, drive
        if int(iterations) != iterations or iterations < 1:
            raise SettingsError(f"iterations must be an integer >= 1, got {iterations!r}")
        if int(collision_persistence) != collision_persistence or collision_persistence < 1:
            raise SettingsError(f"collision_persistence must be an integer >= 1, got "
                                f"{collision_persistence!r}")
        tip_gap = settings.drum_radius - geometry.paddle_radius
        if tip_gap <= 2 * settings.sphere_radius:
            # a sphere caught between a paddle tip and the wall would jam the kinematic rotor
            raise SettingsError(f"sphere_radius {settings.sphere_radius!r}: a sphere must pass between "
                                f"the paddle tips and the wall (gap {tip_gap!r} m)")
        self.dt = float(settings.dem_dt)
        self.n_steps = 0

        self.space = space = _new_space(settings, iterations, collision_persistence)
        self.wall_shapes = _add_wall(space, settings)
        self.rotor = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self.rotor_shapes = _rotor_shapes(self.rotor, geometry, settings)
        space.add(self.rotor, *self.rotor_shapes)
        self.sphere_mass, self.sphere_moment = settings.sphere_mass, settings.sphere_moment
        self.spheres = _add_spheres(space, settings, initial_sphere_positions(settings, geometry),
                                    settings.sphere_radius)

        self._rotor_points, self._rotor_impulses = [], []
        self._wall_impulse = [0.0, 0.0]
        self._n_wall = 0
        # reading impulses costs a Python callback per contact: register only what is used
        if contacts not in ("all", "rotor", "none"):
            raise SettingsError(f"contacts must be 'all', 'rotor' or 'none', got {contacts!r}")
        self.contacts = contacts
        if contacts in ("all", "rotor"):
            space.on_collision(SPHERE, ROTOR, post_solve=self._on_rotor_contact)
        if contacts == "all":
            space.on_collision(SPHERE, WALL, post_solve=self._on_wall_contact)

    # ------------------------------------------------------------------ contacts

    def _on_rotor_contact(self, arbiter, space, data):
        # total_impulse acts on shapes[0], which is the sphere: the handlers are
        # registered as (SPHERE, other) and pymunk orders shapes as in the handler
        j = arbiter.total_impulse
        pts = arbiter.contact_point_set.points
        # a circle contact has one point; several would share the impulse at their mean
        x = sum(0.5 * (c.point_a.x + c.point_b.x) for c in pts) / len(pts)
        y = sum(0.5 * (c.point_a.y + c.point_b.y) for c in pts) / len(pts)
        self._rotor_points.append((x, y))
        self._rotor_impulses.append((-j.x, -j.y))

    def _on_wall_contact(self, arbiter, space, data):
        j = arbiter.total_impulse         # on the sphere, as above
        self._wall_impulse[0] -= j.x
        self._wall_impulse[1] -= j.y
        self._n_wall += 1

    # ------------------------------------------------------------------ stepping

    @property
    def t(self):
        return self.n_steps * self.dt

    def step(self):
        """Advance one DEM step [t, t + dt]; the rotor turns at ω of the midpoint."""
        t0 = self.t
        # exact angle for piecewise-linear ω; setting the angle would lose the load (SPEC §6)
        self.rotor.angular_velocity = float(self.drive.angular_velocity(t0 + 0.5 * self.dt))
        self._rotor_points, self._rotor_impulses = [], []
        self._wall_impulse = [0.0, 0.0]
        self._n_wall = 0
        self.space.step(self.dt)
        self.n_steps += 1
        k = len(self._rotor_points)
        return DEMStepResult(
            t=self.t, dt=self.dt,
            rotor_points=np.array(self._rotor_points, dtype=float).reshape(k, 2),
            rotor_impulses=np.array(self._rotor_impulses, dtype=float).reshape(k, 2),
            wall_impulse=np.array(self._wall_impulse, dtype=float),
            n_rotor_contacts=k, n_wall_contacts=self._n_wall)

    def run(self, t_end):
        """Step until ``t_end`` (to the nearest step); returns the list of DEMStepResult."""
        n_end = self._step_index(t_end)
        return [self.step() for _ in range(max(0, n_end - self.n_steps))]

    def run_dem_only(self, t_end):
        """Step until ``t_end`` without keeping results; returns the wall time in seconds.

        The cost includes reading the contact impulses, which every coupled run needs.
        """
        n_end = self._step_index(t_end)
        start = time.perf_counter()
        while self.n_steps < n_end:
            self.step()
        return time.perf_counter() - start

    def _step_index(self, t_end):
        if not math.isfinite(t_end) or t_end < 0:
            raise SettingsError(f"t_end must be finite and >= 0, got {t_end!r}")
        return int(round(t_end / self.dt))

    # ------------------------------------------------------------------ state

    def sphere_states(self):
        """Positions (n, 2), velocities (n, 2) and angular velocities (n,) of the spheres."""
        pos = np.array([tuple(b.position) for b in self.spheres], dtype=float)
        vel = np.array([tuple(b.velocity) for b in self.spheres], dtype=float)
        omega = np.array([b.angular_velocity for b in self.spheres], dtype=float)
        return pos, vel, omega

    def rotor_angle(self):
        return float(self.rotor.angle)

    def total_sphere_momentum(self):
        return self.sphere_mass * self.sphere_states()[1].sum(axis=0)

    @property
    def total_sphere_weight(self):
        return len(self.spheres) * self.sphere_mass * self.settings.gravity
