"""3D solids with scikit-fem tetrahedra: mesh checks, assembly, a clamped cantilever against
Euler–Bernoulli, and a 2D mesh extruded to 3D against the plane-stress modes."""
import numpy as np
import pytest

from fncf_exu.errors import MeshError, ModeCountError
from fncf_exu.fem.mesh3d import TetMesh, box_tet_mesh, extrude, read_tet_mesh, write_tet_mesh
from fncf_exu.fem.modal import Material, assemble_3d, fixed_interface_modes, free_free_modes

STEEL = Material(E=2.06e11, nu=0.3, rho=7800.0)
L, B, H = 1.0, 0.1, 0.1


def test_box_mesh_volume_mass_and_rigid_modes():
    mesh = box_tet_mesh(0.3, 0.2, 0.1, 3, 2, 2)
    assert mesh.volume == pytest.approx(0.3 * 0.2 * 0.1, rel=1e-13)
    assert mesh.surface_triangles().shape[0] == 2 * 2 * (3 * 2 + 3 * 2 + 2 * 2)
    M, K = assemble_3d(mesh, STEEL)
    ones = np.zeros(3 * mesh.n_nodes)
    ones[0::3] = 1.0
    assert ones @ M @ ones == pytest.approx(STEEL.rho * mesh.volume, rel=1e-12)
    model = free_free_modes(mesh, STEEL, n_modes=5)
    assert model.dim == 3 and model.rigid.shape == (3 * mesh.n_nodes, 6)
    scale = abs(K).max()
    assert np.abs(K @ model.rigid).max() < 1e-9 * scale          # rigid motion stores no energy
    assert np.abs(model.rigid.T @ M @ model.Phi).max() < 1e-10
    assert model.mode_vectors().shape == (5, mesh.n_nodes, 3)


def test_tet_mesh_rejects_bad_input(tmp_path):
    mesh = box_tet_mesh(1, 1, 1, 1, 1, 1)
    with pytest.raises(MeshError, match="outside"):
        TetMesh(mesh.nodes, np.vstack([mesh.tets, [[0, 1, 2, 99]]]))
    flat = mesh.nodes.copy()
    flat[:, 2] = 0.0
    with pytest.raises(MeshError, match="degenerate|coincide"):
        TetMesh(flat, mesh.tets)
    with pytest.raises(MeshError, match="not used"):
        TetMesh(np.vstack([mesh.nodes, [5.0, 5.0, 5.0]]), mesh.tets)
    write_tet_mesh(mesh, tmp_path / "box.vtu")
    back = read_tet_mesh(tmp_path / "box.vtu")
    assert np.array_equal(back.nodes, mesh.nodes) and back.n_tets == mesh.n_tets
    (tmp_path / "junk.vtu").write_text("not a mesh")
    with pytest.raises(MeshError, match="junk.vtu"):
        read_tet_mesh(tmp_path / "junk.vtu")
    with pytest.raises(ModeCountError, match="n_modes=10000"):
        free_free_modes(mesh, STEEL, n_modes=10000)


def _cantilever_f1(n):
    """First clamped bending frequency (Hz) of the L×B×H steel block on n×n/10×n/10 cells."""
    nt = max(1, n // 10)
    mesh = box_tet_mesh(L, B, H, n, nt, nt)
    M, K = assemble_3d(mesh, STEEL)
    clamped = mesh.nodes_where(lambda x, y, z: x < 1e-12)
    omega, Phi = fixed_interface_modes(M, K, (3 * clamped[:, None] + np.arange(3)).ravel(), 2)
    assert np.abs(Phi[3 * clamped]).max() == 0.0
    return omega[0] / (2 * np.pi)


def _euler_bernoulli_f1():
    EI, rhoA = STEEL.E * B * H ** 3 / 12, STEEL.rho * B * H
    return 1.8751040687119611 ** 2 / (2 * np.pi) * np.sqrt(EI / (rhoA * L ** 4))


def test_cantilever_converges_to_euler_bernoulli_at_second_order():
    """P1 tetrahedra are stiff in bending: at 20 and 40 cells along the beam the error must shrink
    at about second order, and the Richardson limit of the two lies within 3 % of Euler–Bernoulli
    (83.02 Hz; L/H = 10, so shear and the clamp's Poisson constraint stay below ~1 %)."""
    f_eb = _euler_bernoulli_f1()
    f20, f40 = _cantilever_f1(20), _cantilever_f1(40)
    e20, e40 = f20 / f_eb - 1, f40 / f_eb - 1
    assert e20 > e40 > 0                          # P1 is too stiff, and less so when refined
    assert e20 / e40 > 3.0                        # measured 3.5 (→ 4 asymptotically)
    richardson = (4 * f40 - f20) / 3
    assert abs(richardson / f_eb - 1) < 0.03


@pytest.mark.slow
def test_cantilever_fine_mesh_within_3_percent():
    f_eb = _euler_bernoulli_f1()
    assert abs(_cantilever_f1(80) / f_eb - 1) < 0.03        # measured +1.99 %


def _inplane_frequencies(model, mesh2d, layers):
    """Frequencies of the modes symmetric about the mid-plane (u_x, u_y even in z, u_z odd)."""
    n2 = mesh2d.n_nodes
    mirror = ((layers - np.arange(layers + 1))[:, None] * n2 + np.arange(n2)).ravel()
    V = model.mode_vectors()
    sym = np.einsum("kpi,kpi->k", V, V[:, mirror] * np.array([1.0, 1.0, -1.0])) / np.einsum("kpi,kpi->k", V, V)
    return model.frequencies_hz[sym > 0.5]


@pytest.fixture(scope="module")
def small_rotor():
    from fncf_exu.rotor.mesher import rotor_mesh
    return rotor_mesh(n_nodes=300, n_boundary=60, probe_node=10 ** 9)


def _nu_zero_gaps(mesh2d, layer_counts):
    mat = Material(nu=0.0)
    f2 = free_free_modes(mesh2d, mat, n_modes=4, use_cache=False).frequencies_hz
    gaps = []
    for layers in layer_counts:
        f3 = _inplane_frequencies(free_free_modes(extrude(mesh2d, mat.thickness, layers), mat,
                                                  n_modes=8), mesh2d, layers)[:4]
        assert np.all(f3 <= f2 * (1 + 1e-9))
        gaps.append(np.mean(1 - f3 / f2))
    return gaps


def test_extruded_rotor_matches_plane_stress_when_nu_is_zero(small_rotor):
    """At ν = 0 plane stress, plane strain and 3D agree for in-plane modes, so the 3D–2D gap is
    discretisation alone: the 3D space holds every 2D field, so 3D ≤ 2D (min–max), and the gap
    closes as layers are added through the thickness (mean of 4 modes, measured 2.69 %, 1.76 %,
    1.02 % at 1, 2, 4 layers; 0.30 % at 8)."""
    gaps = _nu_zero_gaps(small_rotor, (1, 2, 4))
    assert gaps[0] > gaps[1] > gaps[2] > 0
    assert gaps[2] < 0.5 * gaps[0]


@pytest.mark.slow
def test_extruded_rotor_nu_zero_gap_closes_at_eight_layers(small_rotor):
    gaps = _nu_zero_gaps(small_rotor, (4, 8))
    assert gaps[1] < 0.5 * gaps[0] and gaps[1] < 0.005


def test_extruded_rotor_bounded_by_plane_strain(small_rotor):
    """At ν = 0.39 the 3D in-plane modes can only be softer than plane strain (its fields, u_z = 0
    and z-independent, are a subspace of the 3D ones) and lie above plane stress here (measured
    +3.3 % at 2 layers; plane strain is +6.7 %)."""
    mat = Material()
    f_stress = free_free_modes(small_rotor, mat, n_modes=4, use_cache=False).frequencies_hz
    strain = Material(E=mat.E / (1 - mat.nu ** 2))
    object.__setattr__(strain, "nu", mat.nu / (1 - mat.nu))   # plane-strain constants (ν' > 0.5)
    f_strain = free_free_modes(small_rotor, strain, n_modes=4, use_cache=False).frequencies_hz
    f3 = _inplane_frequencies(free_free_modes(extrude(small_rotor, mat.thickness, 2), mat, n_modes=8),
                              small_rotor, 2)[:4]
    assert np.all(f3 <= f_strain * (1 + 1e-9))
    assert np.all(f3 > f_stress)
