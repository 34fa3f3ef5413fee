"""Plane-stress FE assembly and free-free modes: physics checks."""
import numpy as np
import pytest
import scipy.linalg as la
import scipy.sparse as sp

from fncf_exu.errors import MaterialError, ModeCountError
from fncf_exu.fem.modal import Material, assemble, free_free_modes, max_modes, modes_cache_path, rigid_body_modes, save_modes_npz
from fncf_exu.rotor.model import rotor_modal_model
from fncf_exu.rotor.mesher import RotorGeometry, paddle_frame, rotor_mesh
from fncf_exu.fem.mesh import TriMesh, orient_ccw


def plate_mesh(nx, ny, length, width):
    import skfem
    m = skfem.MeshTri.init_tensor(np.linspace(0, length, nx + 1), np.linspace(0, width, ny + 1))
    nodes = m.p.T.copy()
    return TriMesh(nodes, orient_ccw(nodes, m.t.T))


@pytest.fixture(scope="module")
def rotor_model(tmp_path_factory):
    return rotor_modal_model(50, cache_dir=tmp_path_factory.mktemp("modes"))


# --------------------------------------------------------------------------- assembly

def test_mass_reproduces_translation_and_rotation_inertia():
    mat = Material()
    mesh = plate_mesh(6, 5, 1.0, 1.0)
    M, K = assemble(mesh, mat)
    n = mesh.n_nodes
    ex = np.zeros(2 * n)
    ex[0::2] = 1.0
    ey = np.roll(ex, 1)
    rot = np.zeros(2 * n)
    rot[0::2], rot[1::2] = -mesh.nodes[:, 1], mesh.nodes[:, 0]
    rho_t = mat.rho * mat.thickness
    assert ex @ M @ ex == pytest.approx(rho_t * 1.0, rel=1e-12)
    assert ey @ M @ ey == pytest.approx(rho_t * 1.0, rel=1e-12)
    assert ex @ M @ ey == pytest.approx(0.0, abs=1e-14)
    # linear fields are exact in P1: ∫ r² dA over the unit square is 2/3
    assert rot @ M @ rot == pytest.approx(rho_t * 2.0 / 3.0, rel=1e-12)
    for v in (ex, ey, rot):
        assert np.abs(K @ v).max() < 1e-9 * abs(K).max()


def test_stiffness_node_major_energy_of_uniform_strain():
    mat = Material()
    length, width = 2.0, 0.5
    mesh = plate_mesh(7, 3, length, width)
    _, K = assemble(mesh, mat)
    eps = 1e-3
    x, y = mesh.nodes[:, 0], mesh.nodes[:, 1]
    area, t = length * width, mat.thickness
    # uniaxial stress: u = (eps x, -nu eps y) -> energy ½ E eps² t A
    u = np.column_stack([eps * x, -mat.nu * eps * y]).ravel()
    assert 0.5 * u @ K @ u == pytest.approx(0.5 * mat.E * eps ** 2 * t * area, rel=1e-10)
    # uniaxial strain (plane stress): u = (eps x, 0) -> ½ E/(1-nu²) eps² t A
    u = np.column_stack([eps * x, 0 * y]).ravel()
    assert 0.5 * u @ K @ u == pytest.approx(0.5 * mat.E / (1 - mat.nu ** 2) * eps ** 2 * t * area,
                                            rel=1e-10)
    # pure shear gamma: energy ½ G gamma² t A
    u = np.column_stack([eps * y, 0 * x]).ravel()
    G = mat.E / (2 * (1 + mat.nu))
    assert 0.5 * u @ K @ u == pytest.approx(0.5 * G * eps ** 2 * t * area, rel=1e-10)


def test_matrices_symmetric_and_stiffness_has_three_zero_modes():
    mesh = plate_mesh(8, 3, 1.0, 0.3)
    M, K = assemble(mesh, Material())
    assert isinstance(M, sp.csr_matrix) and isinstance(K, sp.csr_matrix)
    assert abs(M - M.T).max() == 0 and abs(K - K.T).max() == 0
    w = la.eigh(K.toarray(), M.toarray(), eigvals_only=True)
    assert np.sum(np.abs(w) < 1e-8 * w.max()) == 3
    assert w.min() > -1e-8 * w.max()


def test_rigid_body_modes_mass_orthonormal():
    mesh = plate_mesh(5, 2, 1.0, 0.2)
    M, K = assemble(mesh, Material())
    R = rigid_body_modes(mesh.nodes, M)
    assert R.shape == (2 * mesh.n_nodes, 3)
    assert np.abs(R.T @ M @ R - np.eye(3)).max() < 1e-12
    assert np.abs(K @ R).max() < 1e-9 * abs(K).max()


# --------------------------------------------------------------------------- free-free plate

BETA_L = np.array([4.730041, 7.853205, 10.995608])


def _beam_omegas(mat, length, width):
    EI = mat.E * mat.thickness * width ** 3 / 12       # in-plane bending, plane stress: E
    rho_a = mat.rho * mat.thickness * width
    return BETA_L ** 2 / length ** 2 * np.sqrt(EI / rho_a)


def test_plate_bending_matches_euler_bernoulli_and_converges():
    mat = Material(E=210e9, nu=0.3, rho=7850.0, thickness=0.01)
    length, width = 1.0, 0.02                           # L/w = 50
    ref = _beam_omegas(mat, length, width)
    errors = {}
    for nx, ny in [(250, 4), (500, 8)]:
        model = free_free_modes(plate_mesh(nx, ny, length, width), mat, n_modes=4,
                                use_cache=False)
        errors[nx] = np.abs(model.omega[:3] / ref - 1)
        print(f"plate {nx}x{ny}: relative errors {errors[nx]}")
        M, K = model.mass, model.stiffness
        assert np.abs(model.rigid.T @ M @ model.Phi).max() <= 1e-10
        assert np.abs(model.Phi.T @ M @ model.Phi - np.eye(4)).max() <= 1e-10
    assert model.n_nodes == 4509
    assert np.all(errors[500] < 0.03)
    assert np.all(errors[500] < 0.5 * errors[250])


def test_sparse_path_agrees_with_dense_full_spectrum():
    # 505 nodes -> 1010 DOFs: free_free_modes takes the shift-invert path
    mesh = plate_mesh(100, 4, 1.0, 0.05)
    mat = Material()
    model = free_free_modes(mesh, mat, n_modes=10, use_cache=False)
    w = la.eigh(model.stiffness.toarray(), model.mass.toarray(), eigvals_only=True)
    assert np.allclose(model.omega ** 2, w[3:13], rtol=1e-8)
    # each kept mode solves the generalised eigenproblem
    M, K, Phi = model.mass, model.stiffness, model.Phi
    residual = K @ Phi - M @ Phi * model.omega ** 2
    assert np.abs(residual).max() < 1e-7 * np.abs(K @ Phi).max()


# --------------------------------------------------------------------------- rotor modes

def test_rotor_modes_orthonormal_and_free_of_rigid_motion(rotor_model):
    m = rotor_model
    M, K, Phi = m.mass, m.stiffness, m.Phi
    assert Phi.shape == (2 * 848, 50)
    assert np.abs(m.rigid.T @ M @ Phi).max() <= 1e-10
    assert np.abs(Phi.T @ M @ Phi - np.eye(50)).max() <= 1e-10
    assert np.abs(Phi.T @ K @ Phi - np.diag(m.omega ** 2)).max() <= 1e-10 * m.omega[-1] ** 2
    assert np.all(np.diff(m.omega) >= 0) and m.omega[0] > 0
    peak = Phi[np.argmax(np.abs(Phi), axis=0), np.arange(50)]
    assert np.all(peak > 0)


def test_rotor_sanity_figures(rotor_model):
    # SPEC §1 figures come from a ~1000-node mesh made elsewhere: orders of magnitude only
    m = rotor_model
    f = m.frequencies_hz
    g = RotorGeometry()
    e_r, e_t = paddle_frame(g, 0)
    load = np.zeros(2 * m.n_nodes)
    load[2 * 430:2 * 430 + 2] = 10.0 * e_t              # 10 N normal to the paddle at its tip
    u = m.Phi @ ((m.Phi.T @ load) / m.omega ** 2)
    tip = float(u[2 * 430:2 * 430 + 2] @ e_t)
    print(f"first flexible {f[:6]} Hz, mode 50 {f[49]:.0f} Hz, tip deflection {tip * 1e3:.4f} mm")
    assert 297 / 1.5 < f[0] < 297 * 1.5
    assert 336 / 1.5 < f[1] < 338 * 1.5
    assert 23e3 / 1.5 < f[49] < 23e3 * 1.5
    assert 0.28e-3 / 1.5 < tip < 0.28e-3 * 1.5


def test_plot_modes(tmp_path, rotor_model):
    from fncf_exu.app.plots import plot_modes
    path = plot_modes(rotor_model, tmp_path / "modes.png")
    with open(path, "rb") as fh:
        assert fh.read(8) == b"\x89PNG\r\n\x1a\n"


# --------------------------------------------------------------------------- cache / export

def test_cache_round_trip_and_key(tmp_path):
    mesh = plate_mesh(30, 3, 1.0, 0.05)
    mat = Material()
    first = free_free_modes(mesh, mat, n_modes=5, cache_dir=tmp_path)
    path = modes_cache_path(mesh, mat, 5, tmp_path)
    assert path.exists()
    stamp = path.stat().st_mtime_ns
    second = free_free_modes(mesh, mat, n_modes=5, cache_dir=tmp_path)
    assert path.stat().st_mtime_ns == stamp
    for name in ("Phi", "omega", "rigid", "nodes", "triangles"):
        assert np.array_equal(getattr(first, name), getattr(second, name))
    assert (first.mass != second.mass).nnz == 0 and (first.stiffness != second.stiffness).nnz == 0
    other = Material(E=3.0e9)
    assert modes_cache_path(mesh, other, 5, tmp_path) != path
    assert modes_cache_path(mesh, mat, 6, tmp_path) != path
    stiffer = free_free_modes(mesh, other, n_modes=5, cache_dir=tmp_path)
    assert np.allclose(stiffer.omega / first.omega, np.sqrt(3.0 / 2.5), rtol=1e-8)


def test_corrupt_cache_is_recomputed(tmp_path):
    mesh = plate_mesh(30, 3, 1.0, 0.05)
    mat = Material()
    good = free_free_modes(mesh, mat, n_modes=5, cache_dir=tmp_path)
    path = modes_cache_path(mesh, mat, 5, tmp_path)
    path.write_bytes(b"not an npz file")
    again = free_free_modes(mesh, mat, n_modes=5, cache_dir=tmp_path)
    assert np.allclose(again.omega, good.omega, rtol=1e-10)
    with np.load(path) as z:                               # rewritten, valid
        assert z["Phi"].shape == good.Phi.shape


def test_env_var_sets_default_cache_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("FNCF_EXU_CACHE", str(tmp_path))
    mesh = plate_mesh(20, 2, 1.0, 0.05)
    free_free_modes(mesh, Material(), n_modes=3)
    assert modes_cache_path(mesh, Material(), 3).parent == tmp_path
    assert modes_cache_path(mesh, Material(), 3).exists()


def test_save_modes_npz(tmp_path, rotor_model):
    path = tmp_path / "modes.npz"
    save_modes_npz(rotor_model, path)
    with np.load(path) as z:
        n2 = 2 * rotor_model.n_nodes
        M = sp.coo_matrix((z["mass_vals"], (z["mass_rows"], z["mass_cols"])), shape=(n2, n2))
        K = sp.coo_matrix((z["stiffness_vals"], (z["stiffness_rows"], z["stiffness_cols"])),
                          shape=(n2, n2))
        assert abs(M.tocsr() - rotor_model.mass).max() == 0
        assert abs(K.tocsr() - rotor_model.stiffness).max() == 0
        assert np.array_equal(z["Phi"], rotor_model.Phi)
        assert np.array_equal(z["nodes"], rotor_model.nodes)
        assert np.array_equal(z["triangles"], rotor_model.triangles)
        assert np.allclose(z["frequencies_hz"], rotor_model.omega / (2 * np.pi))


# --------------------------------------------------------------------------- bad input

@pytest.mark.parametrize("kwargs, pattern", [
    (dict(E=0.0), r"E .*0\.0"),
    (dict(E=-2.5e9), r"E .*-2500000000\.0"),
    (dict(rho=0.0), r"rho .*0\.0"),
    (dict(rho=-1.0), r"rho .*-1\.0"),
    (dict(thickness=0.0), r"thickness .*0\.0"),
    (dict(thickness=-0.02), r"thickness .*-0\.02"),
    (dict(nu=0.5), r"nu .*0\.5"),
    (dict(nu=-1.0), r"nu .*-1\.0"),
])
def test_bad_material_named(kwargs, pattern):
    with pytest.raises(MaterialError, match=pattern):
        Material(**kwargs)


def test_too_many_modes_named():
    mesh = plate_mesh(4, 1, 1.0, 0.25)                     # 10 nodes, 20 DOFs
    limit = max_modes(mesh.n_nodes)
    assert 0 < limit < 2 * mesh.n_nodes - 3
    with pytest.raises(ModeCountError, match=rf"n_modes=500 .*\[1, {limit}\]"):
        free_free_modes(mesh, Material(), n_modes=500, use_cache=False)
    with pytest.raises(ModeCountError, match=r"n_modes=0"):
        free_free_modes(mesh, Material(), n_modes=0, use_cache=False)
    model = free_free_modes(mesh, Material(), n_modes=limit, use_cache=False)
    assert model.n_modes == limit


def test_too_many_modes_rotor():
    with pytest.raises(ModeCountError, match=r"n_modes=2000 .*848 nodes"):
        free_free_modes(rotor_mesh(), Material(), n_modes=2000, use_cache=False)
