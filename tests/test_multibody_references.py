"""The independent references of the multibody scenarios (SPEC §11): structured meshes and node
sets, textbook beam/pendulum/slider-crank solutions (tests/references.py), and Exudyn's FFRF twins
(fncf_exu.bridges.exudyn_multibody) checked against them."""
import dataclasses

import numpy as np
import pytest

from fncf_exu.bridges.exudyn_multibody import (run_pendulum_flexible_ffrf,
                                               run_slider_crank_flexible_ffrf)
from fncf_exu.errors import MeshError, SettingsError
from fncf_exu.fem.modal import free_free_modes
from fncf_exu.fem.shapes import edge_nodes, nearest_node, nodes_on_line, rectangle_mesh
from fncf_exu.multibody_scenarios import PendulumFlexible, SliderCrankFlexible, SmoothRampDrive

import references as ref

PENDULUM = PendulumFlexible()
SLIDER_CRANK = SliderCrankFlexible()


@pytest.fixture(scope="module")
def pendulum_model(modes_cache):
    return PENDULUM.beam.model(cache_dir=modes_cache)


@pytest.fixture(scope="module")
def rod_model(modes_cache):
    return SLIDER_CRANK.rod.model(cache_dir=modes_cache)


# --------------------------------------------------------------------------- meshes and node sets

@pytest.mark.parametrize("pattern", ["alternate", "right", "left"])
def test_rectangle_mesh_tiles_the_rectangle(pattern):
    mesh = rectangle_mesh(0.5, 0.02, 10, 4, origin=(1.0, -0.01), pattern=pattern)
    assert mesh.n_nodes == 11 * 5 and mesh.n_triangles == 2 * 40
    assert mesh.area == pytest.approx(0.5 * 0.02, rel=1e-12)
    assert np.all(mesh.triangle_areas() > 0)                       # CCW
    assert np.allclose(mesh.nodes.min(axis=0), [1.0, -0.01])
    assert np.allclose(mesh.nodes.max(axis=0), [1.5, 0.01])
    assert len(mesh.boundary_nodes()) == 2 * (10 + 4)


def test_node_sets_on_a_rectangle():
    mesh = rectangle_mesh(0.5, 0.02, 100, 4, origin=(0.0, -0.01))
    left = edge_nodes(mesh, x=0.0)
    assert len(left) == 5 and np.allclose(mesh.nodes[left, 0], 0.0)
    assert np.all(np.diff(mesh.nodes[left, 1]) > 0)                # ordered along the line
    assert np.allclose(mesh.nodes[left].mean(axis=0), [0.0, 0.0])
    bottom = edge_nodes(mesh, y=-0.01)
    assert len(bottom) == 101 and np.all(np.diff(mesh.nodes[bottom, 0]) > 0)
    diagonal = nodes_on_line(mesh, (0.0, -0.01), (0.005, 0.005))  # cell diagonals of a 5 mm grid
    assert len(diagonal) == 5
    assert np.allclose(mesh.nodes[nearest_node(mesh, (0.5, 0.0))], [0.5, 0.0])
    assert np.allclose(mesh.nodes[nearest_node(mesh, (0.2512, 0.0011), tol=0.002)], [0.25, 0.0])


def test_shape_bad_input_names_the_value():
    with pytest.raises(MeshError, match="-1"):
        rectangle_mesh(-1, 0.02, 10, 2)
    with pytest.raises(MeshError, match="2.5"):
        rectangle_mesh(1, 0.02, 2.5, 2)
    with pytest.raises(MeshError, match="zigzag"):
        rectangle_mesh(1, 0.02, 10, 2, pattern="zigzag")
    mesh = rectangle_mesh(1.0, 0.1, 10, 2)
    with pytest.raises(MeshError, match="no mesh node on the line"):
        edge_nodes(mesh, x=0.05)
    with pytest.raises(MeshError, match="exactly one"):
        edge_nodes(mesh, x=0.0, y=0.0)
    with pytest.raises(MeshError, match="within 0.01"):
        nearest_node(mesh, (0.55, 0.03), tol=0.01)
    with pytest.raises(SettingsError, match="nx=101"):
        dataclasses.replace(PENDULUM.beam, nx=101)


def test_scenario_node_sets(pendulum_model, rod_model):
    """The node sets every solver of the scenarios uses: where they are, and that they are many."""
    m = pendulum_model
    hinge = PENDULUM.hinge_nodes(m)
    assert len(hinge) == PENDULUM.beam.ny + 1
    assert np.allclose(m.nodes[hinge].mean(axis=0), [0.0, 0.0], atol=1e-15)
    assert np.allclose(m.nodes[PENDULUM.tip_node(m)], [PENDULUM.beam.length, 0.0])
    r = rod_model
    for nodes, x in ((SLIDER_CRANK.crank_pin_nodes(r), 0.0),
                     (SLIDER_CRANK.slider_nodes(r), SLIDER_CRANK.rod.length)):
        assert len(nodes) == SLIDER_CRANK.rod.ny + 1
        assert np.allclose(r.nodes[nodes].mean(axis=0), [x, 0.0], atol=1e-15)
    assert np.allclose(r.nodes[SLIDER_CRANK.mid_span_node(r)], [0.5 * SLIDER_CRANK.rod.length, 0.0])


def _bending_frequencies(model, n):
    V = model.mode_vectors()
    bending = [k for k in range(model.n_modes) if np.abs(V[k, :, 1]).max() > np.abs(V[k, :, 0]).max()]
    return model.frequencies_hz[bending][:n]


def test_free_free_beam_frequencies_converge_to_beam_theory(tmp_path):
    """Plane-stress P1 free-free beam (the pendulum's, L/h = 25): the first three bending
    frequencies converge at second order in the mesh size to Timoshenko beam theory and end within
    3 % of Euler–Bernoulli (shear and rotary inertia lower them by 0.6, 1.7, 3.2 %)."""
    L, h = PENDULUM.beam.length, PENDULUM.beam.height
    mat = PENDULUM.beam.material
    b = mat.thickness
    f_eb = ref.euler_bernoulli_frequencies_hz(mat.E, b * h ** 3 / 12, mat.rho, b * h, L, 3, "free-free")
    f_timo = ref.timoshenko_frequencies_hz(mat.E, mat.nu, mat.rho, b, h, L, 3, "free-free")
    errors = []
    for k in (1, 2, 4):
        mesh = rectangle_mesh(L, h, 100 * k, 4 * k, origin=(0.0, -0.5 * h))
        f = _bending_frequencies(free_free_modes(mesh, mat, 8, use_cache=False), 3)
        errors.append(f / f_timo - 1.0)
    errors = np.array(errors)
    assert np.all(errors > 0)                                      # P1 is stiff: from above
    assert np.all(errors[0] / errors[1] > 3.0) and np.all(errors[1] / errors[2] > 3.0)
    assert np.all(np.abs(errors[-1]) < 0.01)
    assert np.all(np.abs(f / f_eb - 1.0) < 0.03)


# --------------------------------------------------------------------------- the references themselves

def test_beam_theory_references():
    assert np.allclose(ref.euler_bernoulli_beta_l(3, "free-free"), [4.7300, 7.8532, 10.9956], atol=5e-5)
    assert np.allclose(ref.euler_bernoulli_beta_l(3, "clamped-free"), [1.8751, 4.6941, 7.8548], atol=5e-5)
    E, nu, rho, b = 2.5e9, 0.39, 1140.0, 0.02
    for bc in ("free-free", "clamped-free"):
        for h, L in ((0.02, 0.5), (0.001, 0.5)):
            f_eb = ref.euler_bernoulli_frequencies_hz(E, b * h ** 3 / 12, rho, b * h, L, 3, bc)
            f_t = ref.timoshenko_frequencies_hz(E, nu, rho, b, h, L, 3, bc)
            n = ref.euler_bernoulli_beta_l(3, bc) / L
            # first-order shear + rotary inertia correction: Δf/f ≈ −(n r)²(1 + E/(κG))/2, exact
            # at first order for interior wavelengths; a clamped end adds a boundary-layer term
            r2 = h ** 2 / 12
            predicted = -0.5 * n ** 2 * r2 * (1 + 2 * (1 + nu) / ref.cowper_shear_coefficient(nu))
            ratio = (f_t / f_eb - 1.0) / predicted
            if bc == "free-free":
                assert np.all(np.abs(ratio - 1.0) < 0.25), ratio
            else:
                assert np.all((ratio > 1.0) & (ratio < 1.5)), ratio
    I, A = b * 0.02 ** 3 / 12, b * 0.02
    w_eb = ref.cantilever_tip_deflection(1.0, E, I, 0.5)
    assert w_eb == pytest.approx(0.5 ** 3 / (3 * E * I))
    w_t = ref.cantilever_tip_deflection(1.0, E, I, 0.5, nu=nu, A=A)
    assert w_t / w_eb - 1 == pytest.approx(3 * E / (ref.cowper_shear_coefficient(nu) * E / (2 * (1 + nu)))
                                           * (0.02 / 0.5) ** 2 / 12)


def test_double_pendulum_reference():
    """Energy is conserved; with a vanishing second bar the first is a compound pendulum whose
    exact period (an elliptic integral) the ODE must reproduce."""
    dp = ref.DoublePendulum(0.3, 0.4, 0.2, 0.3)
    states = dp.solve(np.linspace(0.0, 2.0, 2001))
    e = dp.energy(states)
    assert np.ptp(e) < 1e-10 * 0.3 * 9.81 * 0.4
    p = dp.points(states)
    assert np.allclose(np.linalg.norm(p["tip"] - p["joint"], axis=1), 0.3)
    single = ref.DoublePendulum(1.0, 1.0, 1e-12, 1.0)
    period = ref.compound_pendulum_period(1.0, 0.5, 1.0 / 12.0, 0.5 * np.pi)
    s = single.solve(np.array([0.25 * period, 0.5 * period, period]))
    assert abs(s[-1, 0]) < 1e-8 and abs(s[1, 0] + np.pi) < 1e-8          # back at 0, turned at −π
    assert abs(s[0, 0] + 0.5 * np.pi) < 1e-8                              # passes hanging at T/4


def test_slider_crank_closed_form_is_a_closed_chain():
    r, l = 0.15, 0.30
    theta = np.linspace(0.0, 4 * np.pi, 401)
    x = ref.slider_crank_position(theta, r, l)
    pin = r * np.column_stack([np.cos(theta), np.sin(theta)])
    assert np.allclose(np.hypot(x - pin[:, 0], pin[:, 1]), l, atol=1e-15)
    phi = ref.slider_crank_rod_angle(theta, r, l)
    assert np.allclose(pin + l * np.column_stack([np.cos(phi), np.sin(phi)]),
                       np.column_stack([x, np.zeros_like(x)]), atol=1e-15)


def test_smooth_ramp_drive_is_c2():
    d = SmoothRampDrive(omega=150.0, t_ramp=0.1)
    t = np.linspace(-0.01, 0.2, 4201)
    h = 1e-6
    w = np.array([d.angular_velocity(s) for s in t])
    a = np.array([d.angular_acceleration(s) for s in t])
    w_fd = (np.array([d.angle(s + h) for s in t]) - np.array([d.angle(s - h) for s in t])) / (2 * h)
    a_fd = (np.array([d.angular_velocity(s + h) for s in t]) - np.array([d.angular_velocity(s - h) for s in t])) / (2 * h)
    assert np.allclose(w_fd, w, atol=1e-6 * 150) and np.allclose(a_fd, a, atol=1e-4 * 1500)
    assert d.angle(0.1) == pytest.approx(0.5 * 150 * 0.1) and w[-1] == 150.0
    assert np.max(np.abs(np.diff(a))) < 0.01 * np.max(a)            # no jump in ω̈'s integral


# --------------------------------------------------------------------------- Exudyn FFRF twins

def _ffrf_pendulum(model, t_end, dt=1e-4, spectral_radius=1.0):
    return run_pendulum_flexible_ffrf(model, PENDULUM, dt=dt, t_end=t_end, spectral_radius=spectral_radius)


def _check_energy(result, tol):
    released = np.max(result["initial_energy"] - result["potential_energy"])   # at rest at t = 0
    drift = np.max(np.abs(result["total_energy"] - result["initial_energy"]))
    assert released > 0 and drift < tol * released, (drift / released)
    assert np.max(result["out_of_plane"]) < 1e-12


def test_ffrf_pendulum_conserves_energy(pendulum_model):
    """ρ∞ = 1, dt 1e-4, 0.25 s (past a third of the fall): total energy from Exudyn's states and
    the FE mass stays within 1e-6 of the potential energy released (measured 3e-8 over 1 s)."""
    _check_energy(_ffrf_pendulum(pendulum_model, 0.25), 1e-6)


@pytest.mark.slow
def test_ffrf_pendulum_conserves_energy_1s(pendulum_model):
    result = _ffrf_pendulum(pendulum_model, 1.0)
    _check_energy(result, 1e-6)
    assert np.min(result["rotation_angle"]) < -0.5 * np.pi                # it swung through


def _quasi_static_tip(model, g):
    """Body-frame quasi-static tip deflection per unit cos θ: the rigid bar's body-frame load
    −ρ A g (1 − 3x/(2L)) cos θ (gravity + angular acceleration) plus the hinge reaction."""
    L = PENDULUM.beam.length
    n = model.n_nodes
    a = np.zeros(2 * n)
    a[1::2] = -g * (1.0 - 1.5 * model.nodes[:, 0] / L)
    f = model.mass @ a
    hinge = PENDULUM.hinge_nodes(model)
    f[2 * hinge + 1] -= f[1::2].sum() / len(hinge)
    tip = PENDULUM.tip_node(model)
    modal = model.Phi[2 * tip + 1] @ ((model.Phi.T @ f) / model.omega ** 2)
    mat = model.material
    b, h = mat.thickness, PENDULUM.beam.height
    _, w = ref.pinned_free_beam_quasi_static(mat.E, b * h ** 3 / 12,
                                             lambda x: -mat.rho * b * h * g * (1.0 - 1.5 * x / L), L)
    return modal, w[-1]


@pytest.fixture(scope="module")
def pendulum_run(pendulum_model):
    return _ffrf_pendulum(pendulum_model, 0.4)


def test_ffrf_pendulum_hinge_reaction_is_the_rigid_bars(pendulum_model, pendulum_run):
    """Rigid bar released from horizontal: θ̈ = −(3g/2L) cos θ, θ̇² = −(3g/L) sin θ, force on the
    bar R = m a_com − m g. Exudyn's joint force is the force on marker 0 (ground), −R; the beam's
    ringing averages out over a first-mode period (measured fit 0.9995, smoothed misfit 3 %)."""
    r = pendulum_run
    th, g, L = r["rotation_angle"], PENDULUM.gravity, PENDULUM.beam.length
    mass = PENDULUM.beam.material.rho * L * PENDULUM.beam.height * PENDULUM.beam.material.thickness
    e = np.column_stack([np.cos(th), np.sin(th)])
    e_perp = np.column_stack([-np.sin(th), np.cos(th)])
    a_com = 0.5 * L * (-(1.5 * g / L) * np.cos(th)[:, None] * e_perp + (3 * g / L) * np.sin(th)[:, None] * e)
    R = mass * a_com - mass * np.array([0.0, -g])
    F = -r["hinge_reaction"]
    dt = r["t"][1] - r["t"][0]
    window = int(round(1.0 / (_bending_frequencies(pendulum_model, 1)[0] * dt)))
    kernel = np.ones(window) / window
    for k in range(2):
        assert F[:, k] @ R[:, k] / (R[:, k] @ R[:, k]) == pytest.approx(1.0, abs=0.01)
        Fs, Rs = np.convolve(F[:, k], kernel, "valid"), np.convolve(R[:, k], kernel, "valid")
        assert np.sqrt(np.mean((Fs - Rs) ** 2) / np.mean(Rs ** 2)) < 0.06


def test_ffrf_pendulum_tip_deflection_is_quasi_static_sized(pendulum_model, pendulum_run):
    """The tip deflection is quasi-static deflection ∝ cos θ plus ringing of the free modes.
    Its least-squares fit k cos θ must match the modal static response of the same FE model to
    2 %, and the Euler–Bernoulli beam scaled by the mesh's measured stiffness excess,
    (f₁,EB / f₁,FE)², to 5 % (P1 triangles at 4 cells across are stiff: k/EB ≈ 0.88)."""
    m = pendulum_model
    result = pendulum_run
    c = np.cos(result["rotation_angle"])
    tip = result["tip_deflection"][:, 1]
    k = float(tip @ c / (c @ c))
    modal, eb = _quasi_static_tip(m, PENDULUM.gravity)
    assert k == pytest.approx(modal, rel=0.02)
    mat, h = m.material, PENDULUM.beam.height
    f1_eb = ref.euler_bernoulli_frequencies_hz(mat.E, mat.thickness * h ** 3 / 12, mat.rho,
                                               mat.thickness * h, PENDULUM.beam.length, 1, "free-free")[0]
    stiffness_excess = (f1_eb / _bending_frequencies(m, 1)[0]) ** 2
    assert k / eb == pytest.approx(stiffness_excess, rel=0.05)
    assert np.max(np.abs(tip)) < 3.0 * abs(eb)                          # step response ≤ 2× static


def _slider_error(model, scenario, dt=1e-4, t_end=None):
    result = run_slider_crank_flexible_ffrf(model, scenario, dt=dt, t_end=t_end)
    theta_exact = np.array([scenario.drive.angle(t) for t in result["t"]])
    assert np.allclose(result["crank_angle"], theta_exact, atol=1e-12)
    x = ref.slider_crank_position(result["crank_angle"], scenario.crank_length, scenario.rod.length)
    assert np.max(result["out_of_plane"]) < 1e-12
    return np.max(np.abs(result["slider_x"] - x)) / scenario.crank_length, result


def test_ffrf_slider_crank_rigid_limit(modes_cache):
    """Rod stiffened 1e4×: the slider follows the rigid closed form to ≤ 1e-3 crank lengths
    (measured 2.8e-8 over 0.5 s; 2.0e-4 with the real steel rod, the flexible rod's own motion)."""
    stiff = dataclasses.replace(SLIDER_CRANK.rod, material=dataclasses.replace(
        SLIDER_CRANK.rod.material, E=SLIDER_CRANK.rod.material.E * 1e4))
    scenario = dataclasses.replace(SLIDER_CRANK, rod=stiff)
    error, result = _slider_error(stiff.model(cache_dir=modes_cache), scenario, t_end=0.2)
    assert error <= 1e-3
    assert np.max(result["slider_x"]) - np.min(result["slider_x"]) > 1.9 * SLIDER_CRANK.crank_length


def test_ffrf_slider_crank_flexibility_scales_as_compliance(rod_model, modes_cache):
    """Real rod vs 100× stiffer: deviation from the rigid slider and mid-span deflection both
    shrink by the stiffness ratio (linear elasticity, loads set by the rigid motion)."""
    stiff = dataclasses.replace(SLIDER_CRANK.rod, material=dataclasses.replace(
        SLIDER_CRANK.rod.material, E=SLIDER_CRANK.rod.material.E * 100))
    e_real, r_real = _slider_error(rod_model, SLIDER_CRANK, t_end=0.2)
    e_stiff, r_stiff = _slider_error(stiff.model(cache_dir=modes_cache),
                                     dataclasses.replace(SLIDER_CRANK, rod=stiff), t_end=0.2)
    d_real = np.max(np.abs(r_real["mid_span_deflection"][:, 1]))
    d_stiff = np.max(np.abs(r_stiff["mid_span_deflection"][:, 1]))
    assert 1e-5 < e_real < 1e-3
    assert e_real / e_stiff == pytest.approx(100, rel=0.1)
    assert d_real / d_stiff == pytest.approx(100, rel=0.1)


def _differences(runs, key):
    base = runs[0]["t"]
    values = [r[key][np.searchsorted(r["t"], base - 1e-12)] for r in runs]
    return np.array([np.sqrt(np.mean((values[i] - values[i + 1]) ** 2)) for i in range(len(values) - 1)])


def test_ffrf_slider_crank_converges_second_order_in_dt(rod_model):
    """Differences between dt = 2e-4, 1e-4, 5e-5 shrink by ≈ 4 per halving (measured 3.8–4.0)."""
    runs = [run_slider_crank_flexible_ffrf(rod_model, SLIDER_CRANK, dt=dt, t_end=0.1)
            for dt in (2e-4, 1e-4, 5e-5)]
    for key in ("mid_span_deflection", "slider_x"):
        d = _differences(runs, key)
        assert 3.0 < d[0] / d[1] < 5.0, (key, d)


def test_ffrf_pendulum_converges_second_order_in_dt(pendulum_model):
    """Two modes (353 Hz at most): differences between dt = 2e-4, 1e-4, 5e-5 shrink by ≈ 4
    (measured 3.9). With all 10 modes (up to 3.5 kHz, released by a step load) the ratios are
    2.8–3: the upper modes' phase is not resolved at these steps, a pre-asymptotic error."""
    m = pendulum_model.truncated(2)
    runs = [_ffrf_pendulum(m, 0.05, dt=dt) for dt in (2e-4, 1e-4, 5e-5)]
    for key in ("tip_deflection", "rotation_angle"):
        d = _differences(runs, key)
        assert 3.0 < d[0] / d[1] < 5.0, (key, d)
