"""DEM loading with pymunk (SPEC §1, §6): physics checks, not stored outputs."""
import hashlib
import math

import numpy as np
import pymunk
import pytest

from fncf_exu.rotor.drum import DEMStepResult, DrumDEM, DrumSettings, to_body_frame
from fncf_exu.errors import SettingsError
from fncf_exu.rotor.mesher import RotorGeometry, rotor_mesh

BALANCE_TOL = 1e-9          # N·s per step


def _momentum_residuals(dem, t_end):
    """Per step: |Σ m Δv − (impulses the spheres receive + M g dt)|, and the results."""
    weight_impulse = np.array([0.0, -dem.total_sphere_weight * dem.dt])
    _, v0, _ = dem.sphere_states()
    residuals, results = [], []
    while dem.t < t_end - 0.5 * dem.dt:
        r = dem.step()
        _, v1, _ = dem.sphere_states()
        received = -r.rotor_impulses.sum(axis=0) - r.wall_impulse + weight_impulse
        residuals.append(np.abs(dem.sphere_mass * (v1 - v0).sum(axis=0) - received).max())
        results.append(r)
        v0 = v1
    return np.array(residuals), results


def _history_digest(results):
    h = hashlib.sha256()
    for r in results:
        for a in (r.rotor_points, r.rotor_impulses, r.wall_impulse):
            h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


@pytest.fixture(scope="module")
def default_run():
    """One default run to 0.6 s: rest and settling, spin-up, 100 rpm."""
    dem = DrumDEM()
    initial = dem.sphere_states()
    residuals, results = _momentum_residuals(dem, 0.3)
    at_03 = dem.sphere_states(), _history_digest(results)
    more_residuals, more = _momentum_residuals(dem, 0.5)
    angle_05 = dem.rotor_angle()
    last_residuals, last = _momentum_residuals(dem, 0.6)
    return dict(dem=dem, initial=initial, at_03=at_03, angle_05=angle_05,
                residuals=np.concatenate([residuals, more_residuals, last_residuals]),
                results=results + more + last)


# ----------------------------------------------------------------------------- momentum

def test_momentum_balance_every_step(default_run):
    """Σ m Δv = −(rotor + wall impulses) + M g dt on every step, spin-up included."""
    res = default_run["residuals"]
    assert len(res) == 6000
    assert res.max() <= BALANCE_TOL, f"max residual {res.max():.3e} N·s"


def test_persistence_3_breaks_the_balance():
    """With pymunk's default persistence (3) the stale accumulated impulse of a contact
    that re-forms is reported but never applied. Measured here over 0.35 s: 64 of 3500
    steps off by more than 1e-9 N·s, the worst by ~40 × M g dt; with persistence 1 the
    worst step is off by ~3e-16 N·s.
    """
    dem = DrumDEM(collision_persistence=3)
    res, _ = _momentum_residuals(dem, 0.35)
    weight_impulse = dem.total_sphere_weight * dem.dt
    bad = res > BALANCE_TOL
    assert bad.sum() >= 10, f"only {bad.sum()} steps violate the balance"
    assert res.max() > 0.1 * weight_impulse


# ----------------------------------------------------------------------------- loads

def test_static_support_equals_weight(default_run):
    dem, results = default_run["dem"], default_run["results"]
    window = [r for r in results if 0.1 < r.t <= 0.2 + 1e-12]
    assert len(window) == 1000
    support = sum(-(r.rotor_impulses.sum(axis=0) + r.wall_impulse)[1] for r in window)
    ratio = support / (len(window) * dem.dt) / dem.total_sphere_weight
    assert abs(ratio - 1) < 0.01, f"support/weight = {ratio:.5f}"


def test_drive_torque_resists_rotation(default_run):
    results = default_run["results"]
    spinning = [r for r in results if r.t > 0.4]
    torque = np.mean([r.rotor_torque for r in spinning])
    assert all(r.n_rotor_contacts > 0 for r in spinning[::100])
    assert torque < 0, f"mean drive torque {torque:.4g} N·m"
    # every contact point lies on the rotor's surface (within a slop and a step's motion)
    g = default_run["dem"].geometry
    pts = np.concatenate([r.rotor_points for r in spinning[::50]])
    angles = np.repeat([default_run["dem"].drive.angle(r.t) for r in spinning[::50]],
                       [r.n_rotor_contacts for r in spinning[::50]])
    body = np.array([to_body_frame(p[None], p[None], a)[0][0] for p, a in zip(pts, angles)])
    assert np.abs(g.signed_distance(body)).max() < 1e-3


def test_kinematic_angle_follows_drive(default_run):
    """Midpoint ω is exact for piecewise-linear ω when steps meet the kinks at 0.2 and 0.3 s."""
    dem = default_run["dem"]
    expected = dem.drive.angle(0.5)
    assert default_run["angle_05"] == pytest.approx(expected, rel=1e-9)


def test_impulse_sign_on_resting_sphere():
    """A sphere resting on top of the hub pushes the rotor down with its weight."""
    dem = DrumDEM(DrumSettings(n_spheres=1))
    body = dem.spheres[0]
    r = dem.settings.sphere_radius
    body.position = (0.0, dem.geometry.hub_radius + r)
    for _ in range(200):
        res = dem.step()
    weight_impulse = dem.sphere_mass * dem.settings.gravity * dem.dt
    assert res.n_rotor_contacts == 1 and res.n_wall_contacts == 0
    np.testing.assert_allclose(res.rotor_impulses[0], [0.0, -weight_impulse], atol=1e-6 * weight_impulse)
    np.testing.assert_allclose(res.rotor_points[0], [0.0, dem.geometry.hub_radius], atol=2e-5)
    np.testing.assert_allclose(res.wall_impulse, 0.0)
    assert isinstance(res, DEMStepResult)
    np.testing.assert_allclose(res.rotor_forces[0], res.rotor_impulses[0] / dem.dt)


def test_impulse_sign_on_wall():
    """A sphere at rest at the bottom of the drum pushes the wall down with its weight."""
    dem = DrumDEM(DrumSettings(n_spheres=1))
    dem.spheres[0].position = (0.0, -dem.settings.drum_radius + dem.settings.sphere_radius)
    dem.run(0.1)
    results = dem.run(0.2)
    weight_impulse = dem.sphere_mass * dem.settings.gravity * dem.dt
    assert all(r.n_rotor_contacts == 0 and r.n_wall_contacts >= 1 for r in results)
    mean = np.mean([r.wall_impulse for r in results], axis=0)
    np.testing.assert_allclose(mean, [0.0, -weight_impulse], atol=1e-3 * weight_impulse)


# ----------------------------------------------------------------------------- determinism

def test_same_seed_is_bitwise_reproducible(default_run):
    dem = DrumDEM()
    _, results = _momentum_residuals(dem, 0.3)
    (pos, vel, omega), digest = default_run["at_03"]
    p2, v2, w2 = dem.sphere_states()
    assert np.array_equal(pos, p2) and np.array_equal(vel, v2) and np.array_equal(omega, w2)
    assert _history_digest(results) == digest


def test_different_seed_differs(default_run):
    other = DrumDEM(DrumSettings(seed=1))
    assert not np.array_equal(other.sphere_states()[0], default_run["initial"][0])


def test_sphere_mass_and_moment_are_real_spheres():
    dem = DrumDEM(DrumSettings(n_spheres=2))
    s = dem.settings
    mass = s.sphere_density * 4 / 3 * math.pi * s.sphere_radius ** 3
    assert mass == pytest.approx(0.0329, rel=0.01)
    for body in dem.spheres:
        assert body.mass == pytest.approx(mass, rel=1e-14)
        assert body.moment == pytest.approx(0.4 * mass * s.sphere_radius ** 2, rel=1e-14)


def test_space_settings():
    dem = DrumDEM()
    assert not dem.space.threaded
    assert dem.space.collision_persistence == 1
    assert dem.space.collision_slop == dem.settings.collision_slop
    assert dem.space.gravity == (0.0, -dem.settings.gravity)
    assert dem.rotor.body_type == pymunk.Body.KINEMATIC
    assert len(dem.spheres) == dem.settings.n_spheres


# ----------------------------------------------------------------------------- geometry

def _union_boundary_samples(shapes, spacing):
    """Points on the boundary of the union of the rotor shapes (body frame, angle 0)."""
    samples = []
    for shape in shapes:
        if isinstance(shape, pymunk.Circle):
            n = int(math.ceil(2 * math.pi * shape.radius / spacing))
            a = 2 * math.pi * np.arange(n) / n
            pts = np.array(tuple(shape.offset)) + shape.radius * np.column_stack([np.cos(a), np.sin(a)])
        else:
            v = np.array([tuple(p) for p in shape.get_vertices()])
            pts = []
            for a, b in zip(v, np.roll(v, -1, axis=0)):
                n = int(math.ceil(np.linalg.norm(b - a) / spacing))
                pts.append(a + np.arange(n)[:, None] / n * (b - a))
            pts = np.concatenate(pts)
        for p in pts:
            inside_other = any(other is not shape and other.point_query(tuple(p)).distance < -1e-9
                               for other in shapes)
            if not inside_other:
                samples.append(p)
    return np.array(samples)


def _distance_to_segments(points, a, b):
    ab = b - a
    t = np.clip(np.einsum("pkd,kd->pk", points[:, None] - a, ab) / np.einsum("kd,kd->k", ab, ab), 0, 1)
    closest = a + t[..., None] * ab
    return np.linalg.norm(points[:, None] - closest, axis=2).min(axis=1)


def test_rotor_shapes_cover_the_fe_outline():
    mesh = rotor_mesh()
    geometry = RotorGeometry()
    dem = DrumDEM(DrumSettings(n_spheres=1), geometry=geometry)
    assert dem.rotor_angle() == 0.0
    h = mesh.edge_length_mean()
    outer = lambda i: np.hypot(*mesh.nodes[i]) > 1.5 * geometry.bore_radius
    nodes = np.array([i for i in mesh.boundary_nodes() if outer(i)])
    edges = np.array([e for e in mesh.boundary_edges() if outer(e[0]) and outer(e[1])])
    samples = _union_boundary_samples(dem.rotor_shapes, spacing=0.05 * h)
    # every outer FE boundary node is near the shapes' outline, and vice versa
    d_nodes = np.linalg.norm(mesh.nodes[nodes][:, None] - samples[None], axis=2).min(axis=1)
    assert d_nodes.max() <= h
    d_samples = _distance_to_segments(samples, mesh.nodes[edges[:, 0]], mesh.nodes[edges[:, 1]])
    assert d_samples.max() <= h
    # much closer in fact: only the FE chords on the hub arc deviate (by their sagitta)
    assert d_samples.max() < 0.05 * h
    # every FE boundary node lies in or on the shapes
    for p in mesh.nodes[nodes]:
        assert min(s.point_query(tuple(p)).distance for s in dem.rotor_shapes) < 1e-9


def test_initial_arrangement_is_valid(default_run):
    dem = default_run["dem"]
    s, g = dem.settings, dem.geometry
    pos, vel, omega = default_run["initial"]
    assert pos.shape == (72, 2)
    assert np.all(vel == 0) and np.all(omega == 0)
    dist = np.linalg.norm(pos[:, None] - pos[None], axis=2) + np.eye(len(pos))
    assert dist.min() > 2 * s.sphere_radius
    assert np.hypot(pos[:, 0], pos[:, 1]).max() < s.drum_radius - s.sphere_radius
    assert g.signed_distance(pos).min() > s.sphere_radius


def test_to_body_frame_round_trip():
    rng = np.random.default_rng(3)
    p, v = rng.normal(size=(5, 2)), rng.normal(size=(5, 2))
    angle = 0.7
    pb, vb = to_body_frame(p, v, angle)
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    np.testing.assert_allclose(pb @ rot.T, p, atol=1e-15)
    np.testing.assert_allclose(vb @ rot.T, v, atol=1e-15)
    # a moment about the origin is frame independent
    moment = lambda a, b: a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    np.testing.assert_allclose(moment(pb, vb), moment(p, v), atol=1e-14)


# ----------------------------------------------------------------------------- settings

@pytest.mark.parametrize("name, value", [
    ("drum_radius", -0.15), ("n_spheres", 0), ("n_spheres", 2.5), ("sphere_radius", 0.0),
    ("sphere_density", float("nan")), ("restitution", 1.5), ("friction", -0.1),
    ("gravity", float("inf")), ("dem_dt", 0.0), ("collision_slop", 0.1), ("seed", -1),
    ("sphere_radius", 0.2),
])
def test_bad_settings_raise(name, value):
    with pytest.raises(SettingsError, match=name) as info:
        DrumSettings(**{name: value})
    assert repr(value) in str(info.value)


@pytest.mark.parametrize("kwargs, named", [
    (dict(n_spheres=400), "400"),            # do not fit around the rotor
    (dict(sphere_radius=0.013), "0.013"),    # cannot pass between paddle tip and wall
])
def test_spheres_that_do_not_fit_raise(kwargs, named):
    with pytest.raises(SettingsError, match=named):
        DrumDEM(DrumSettings(**kwargs))


def test_bad_constructor_flags_raise():
    with pytest.raises(SettingsError, match="iterations"):
        DrumDEM(iterations=0)
    with pytest.raises(SettingsError, match="collision_persistence"):
        DrumDEM(collision_persistence=0)
    with pytest.raises(SettingsError, match="t_end"):
        DrumDEM(DrumSettings(n_spheres=1)).run(float("nan"))
