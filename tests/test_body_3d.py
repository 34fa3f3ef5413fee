"""The 3D FNCF form on solid models: G(X) with X_z, M = Bᵀ M_FE B with the FE mass as given."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fncf_exu.bridges import exudyn_rotor_disc as rd
from fncf_exu.errors import SettingsError
from fncf_exu.fem.mesh3d import box_tet_mesh
from fncf_exu.fem.modal import Material, ModalModel, free_free_modes
from fncf_exu.items.body_fncf import FORM_SPECS, FNCFBody


@pytest.fixture(scope="module")
def disc():
    """Exudyn's rotor disc: lumped Abaqus mass with a 0.1 kg point mass, 8 modes."""
    return ModalModel.FromFEMinterface(rd.rotor_disc_fem()[0])


@pytest.fixture(scope="module")
def block():
    """A tet block with consistent mass (not diagonal, not of the lumped kind)."""
    return free_free_modes(box_tet_mesh(0.4, 0.1, 0.05, 4, 2, 1), Material(E=2.06e11, nu=0.3, rho=7800.0),
                           n_modes=6)


def _state(body, lay, rng, scale=1e-3):
    A = Rotation.from_rotvec(rng.standard_normal(3)).as_matrix()
    delta = scale * rng.standard_normal(lay.ma)
    q = np.zeros(lay.nq)
    rho = A.flatten(order="F")
    q[lay.t], q[lay.rho], q[lay.delta] = rng.standard_normal(3) * 0.01, rho, delta
    q[lay.gamma] = np.outer(delta, rho).ravel()
    return q, A, delta


def test_G_uses_all_three_coordinates(rng):
    spec = FORM_SPECS["3d"]
    X = rng.standard_normal((7, 3))
    A = Rotation.from_rotvec(rng.standard_normal(3)).as_matrix()
    assert np.abs(spec.G(X) @ A.flatten(order="F") - X @ A.T).max() < 1e-15
    X2 = X[:, :2]                                   # a planar mesh is the z = 0 case
    assert np.array_equal(spec.G(X2), spec.G(np.column_stack([X2, np.zeros(7)])))
    with pytest.raises(SettingsError, match="cannot carry z"):
        FORM_SPECS["compact"].G(X)


@pytest.mark.parametrize("name", ["disc", "block"])
def test_position_field_and_kinetic_energy_with_full_fe_mass(name, request, rng):
    model = request.getfixturevalue(name)
    body = FNCFBody(model, "3d")
    lay = body.layout()
    q, A, delta = _state(body, lay, rng)
    u = (model.Phi @ delta).reshape(-1, 3)
    expected = q[lay.t] + (model.nodes + u) @ A.T
    assert np.abs(body.positions(lay, q) - expected).max() < 1e-14
    assert np.abs(body.constraints(lay, q)).max() < 1e-14
    v = rng.standard_normal(lay.nq)
    xdot = body.B[:, lay.full_index] @ v
    assert 0.5 * v @ lay.mass @ v == pytest.approx(0.5 * xdot @ (model.mass @ xdot), rel=1e-12)
    total = model.mass[0::3, 0::3].sum()
    assert np.allclose(body.mass_full[:3, :3], total * np.eye(3), rtol=1e-13, atol=0)


def test_free_spin_velocity_and_inertia(disc, rng):
    """Ȧ = ω̃A gives nodal velocities ω × (x − t) and the FE rigid-body kinetic energy ½ωᵀJω."""
    body = FNCFBody(disc, "3d")
    lay = body.layout()
    q, A, delta = _state(body, lay, rng)
    w = rng.standard_normal(3) * 100
    v = body.initial_velocity(lay, q, velocity=[1.0, 2.0, 3.0], angular_velocity=w)
    assert np.abs(body.constraint_jacobian(lay, q) @ v).max() < 1e-12
    x = body.positions(lay, q)
    xdot = (body.B[:, lay.full_index] @ v).reshape(-1, 3)
    assert np.abs(xdot - ([1.0, 2.0, 3.0] + np.cross(w, x - q[lay.t]))).max() < 1e-10
    # independent: J from the lumped nodal masses and the deformed body-frame positions
    r = x - q[lay.t]
    m_node = disc.mass.diagonal()[0::3]
    J = np.einsum("p,pij->ij", m_node, np.einsum("pk,pk->p", r, r)[:, None, None] * np.eye(3)
                  - np.einsum("pi,pj->pij", r, r))
    v_rot = body.initial_velocity(lay, q, angular_velocity=w)
    assert 0.5 * v_rot @ lay.mass @ v_rot == pytest.approx(0.5 * w @ J @ w, rel=1e-12)


def test_constraint_jacobian_matches_finite_differences(block, rng):
    body = FNCFBody(block, "3d")
    lay = body.layout()
    q, _, _ = _state(body, lay, rng)
    q = q + 1e-3 * rng.standard_normal(lay.nq)          # off the constraint manifold too
    Cq = body.constraint_jacobian(lay, q)
    eps = 1e-7
    fd = np.column_stack([(body.constraints(lay, q + eps * e) - body.constraints(lay, q - eps * e)) / (2 * eps)
                          for e in np.eye(lay.nq)])
    assert np.abs(Cq - fd).max() < 1e-7


def test_node_set_marker_is_the_weighted_mean(disc):
    body = FNCFBody(disc, "3d")
    lay = body.layout()
    q = body.initial_coordinates(lay, 0.3, 1e-3 * np.ones(8))
    nodes, weights = rd.support_node_sets(rd.rotor_disc_fem(compute_modes=False)[0])[1]
    W = body.node_set_matrix(lay, nodes, weights)
    assert np.abs(W @ q - weights @ body.positions(lay, q)[nodes]).max() < 1e-15


def test_planar_forms_reject_a_3d_model(block):
    for form in ("planar", "compact"):
        with pytest.raises(SettingsError, match="needs form '3d'"):
            FNCFBody(block, form)
