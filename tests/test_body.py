"""The FNCF body: kinematics, mass, constraints and their derivatives, in all three forms."""
import numpy as np
import pytest

from fncf_exu.items.body_fncf import FORMS, FNCFBody, resolve_form
from fncf_exu.errors import SettingsError


def random_state(body, lay, rng, theta=0.7, scale=1e-3):
    """A consistent configuration (constraints hold) and a random velocity."""
    delta = scale * rng.standard_normal(lay.ma)
    q = body.initial_coordinates(lay, theta, delta)
    q[lay.t] = rng.standard_normal(body.d) * 0.01
    return q, rng.standard_normal(lay.nq)


@pytest.mark.parametrize("form", FORMS)
def test_sizes_match_the_spec(rotor10, form):
    body = FNCFBody(rotor10, form)
    lay = body.layout()
    m = 10
    expected = {"3d": (12 + 10 * m, 6 + 9 * m), "planar": (6 + 5 * m, 3 + 4 * m), "compact": (4 + 3 * m, 1 + 2 * m)}
    assert (lay.nq, lay.nc) == expected[form]


@pytest.mark.parametrize("form", FORMS)
def test_position_field_is_rigid_motion_plus_rotated_deflection(rotor10, form, rng):
    body = FNCFBody(rotor10, form)
    lay = body.layout()
    theta, delta = 0.9, 1e-3 * rng.standard_normal(10)
    q = body.initial_coordinates(lay, theta, delta)
    q[lay.t[:2]] = [0.01, -0.02]
    A = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    u = (rotor10.Phi @ delta).reshape(-1, 2)
    expected = np.array([0.01, -0.02]) + (rotor10.nodes + u) @ A.T
    assert np.abs(body.positions(lay, q)[:, :2] - expected).max() < 1e-14
    assert np.abs(body.constraints(lay, q)).max() < 1e-15


@pytest.mark.parametrize("form", FORMS)
def test_kinetic_energy_equals_fe_kinetic_energy(rotor10, form, rng):
    """½ q̇ᵀ M q̇ equals ½ ẋᵀ M_FE ẋ of the nodal velocities (M = Bᵀ M_FE B)."""
    body = FNCFBody(rotor10, form)
    lay = body.layout()
    q, v = random_state(body, lay, rng)
    xdot = (body.B[:, lay.full_index] @ v).reshape(-1, body.d)[:, :2].ravel()
    T_fe = 0.5 * xdot @ (rotor10.mass @ xdot)
    if form == "3d":   # z velocities carry mass too
        zdot = (body.B[:, lay.full_index] @ v).reshape(-1, 3)[:, 2]
        T_fe += 0.5 * zdot @ (rotor10.mass[0::2, 0::2] @ zdot)
    assert 0.5 * v @ lay.mass @ v == pytest.approx(T_fe, rel=1e-12)
    total_area_mass = rotor10.material.rho * rotor10.material.thickness * _area(rotor10)
    assert body.mass_total == pytest.approx(total_area_mass, rel=1e-12)


def _area(model):
    p = model.nodes[model.triangles]
    return 0.5 * np.sum((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
                        - (p[:, 2, 0] - p[:, 0, 0]) * (p[:, 1, 1] - p[:, 0, 1]))


@pytest.mark.parametrize("form", FORMS)
def test_jacobian_hessian_and_velocity_term_against_finite_differences(rotor10, form, rng):
    body = FNCFBody(rotor10, form)
    lay = body.layout([0, 3, 7])
    q = rng.standard_normal(lay.nq)
    v = rng.standard_normal(lay.nq)
    lam = rng.standard_normal(lay.nc)
    Cq = body.constraint_jacobian(lay, q)
    eps = 1e-6
    fd = np.column_stack([(body.constraints(lay, q + eps * e) - body.constraints(lay, q - eps * e)) / (2 * eps)
                          for e in np.eye(lay.nq)])
    assert np.abs(Cq - fd).max() < 1e-8
    assert np.abs(body.constraint_jacobian_T_times(lay, q, lam) - Cq.T @ lam).max() < 1e-12
    H = body.constraint_hessian(lay, lam)
    fdH = np.column_stack([(body.constraint_jacobian(lay, q + eps * e) - body.constraint_jacobian(lay, q - eps * e)).T
                           @ lam / (2 * eps) for e in np.eye(lay.nq)])
    assert np.abs(H - fdH).max() < 1e-7
    # q̇ᵀ H_i q̇ is the second derivative of c_i along q + s q̇
    s = 1e-4
    c2 = (body.constraints(lay, q + s * v) - 2 * body.constraints(lay, q) + body.constraints(lay, q - s * v)) / s ** 2
    assert np.abs(body.constraint_velocity_term(lay, v) - c2).max() < 1e-5


@pytest.mark.parametrize("form", FORMS)
def test_body_frame_load_gives_virtual_work_of_rotated_force(rotor10, form, rng):
    """Q·q̇ equals Σ f_p·ẋ_p with f_p = A f̄_p (virtual power of the nodal forces)."""
    body = FNCFBody(rotor10, form)
    lay = body.layout()
    q, v = random_state(body, lay, rng, theta=1.3)
    nodes = np.array([5, 100, 430])
    fbar = rng.standard_normal((3, 2))
    P = body.body_load_matrix(lay, nodes, fbar)
    Q = P @ q[lay.rho]
    A = body.spec.rotation(q[lay.rho])[:2, :2]
    xdot = (body.B[:, lay.full_index] @ v).reshape(-1, body.d)[nodes, :2]
    assert Q @ v == pytest.approx(np.sum((fbar @ A.T) * xdot), rel=1e-12)
    Qg = body.global_load_vector(lay, nodes, np.pad(fbar, ((0, 0), (0, body.d - 2))))
    assert Qg @ v == pytest.approx(np.sum(fbar * xdot), rel=1e-12)


def test_reduction_is_index_selection(rotor10):
    body = FNCFBody(rotor10, "compact")
    full, part = body.layout(), body.layout([1, 4])
    idx = np.concatenate([full.t, full.rho, full.delta[[1, 4]], full.gamma.reshape(10, 2)[[1, 4]].ravel()])
    assert np.array_equal(part.mass, full.mass[np.ix_(idx, idx)])
    assert part.nq == 4 + 3 * 2 and part.nc == 1 + 2 * 2


def test_seed_energy_and_modal_energy_agree_for_a_body_at_rest_frame(rotor10, rng):
    """With the frame at rest, γ̇_k = δ̇_k ρ: the seed's per-mode kinetic energy is the modal one
    up to the gyroscopic cross terms, which vanish for one active mode."""
    body = FNCFBody(rotor10, "compact")
    lay = body.layout([2])
    q = body.initial_coordinates(lay, 0.4, [2e-4])
    v = np.zeros(lay.nq)
    v[lay.delta] = [0.3]
    v[lay.gamma] = 0.3 * q[lay.rho]
    seed = body.coordinate_energy(lay, q, v)
    modal = body.modal_energy(lay, q, v)
    assert seed == pytest.approx(modal, rel=1e-12)


def test_form_resolution():
    assert resolve_form("auto") == "compact"
    assert resolve_form("auto", planar_scene=False) == "3d"
    with pytest.raises(SettingsError, match="'spherical'"):
        resolve_form("spherical")
    with pytest.raises(SettingsError, match="'compact' is planar"):
        resolve_form("compact", planar_scene=False)
