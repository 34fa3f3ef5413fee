"""ModalModel from Exudyn's FEMinterface (Abaqus import), Craig–Bampton Ritz step, bad input,
and Exudyn's own FFRF test model (TestModels/objectFFRFreducedOrderTest.py) run by us."""
import re

import numpy as np
import pytest
import scipy.linalg as la

from fncf_exu.bridges import exudyn_rotor_disc as rd
from fncf_exu.errors import FEModelError, MeshError, ModeCountError
from fncf_exu.fem.abaqus import read_abaqus_fem
from fncf_exu.fem.modal import ModalModel, fixed_interface_modes

SPEC_FREQUENCIES_HZ = [104.38, 104.62, 187.8, 212.3, 224.2, 237.8, 284.03, 284.17]   # SPEC §14


@pytest.fixture
def fem():
    return rd.rotor_disc_fem()[0]


@pytest.fixture(scope="module")
def disc_model():
    return ModalModel.FromFEMinterface(rd.rotor_disc_fem()[0])


def test_rotor_disc_model_as_exudyn_builds_it(disc_model):
    m = disc_model
    assert (m.dim, m.n_nodes, m.elements["Hex8"].shape, m.rigid.shape) == (3, 115, (48, 8), (345, 6))
    raw = np.loadtxt(rd.data_dir() / "rotorDiscTestMASS1.mtx")
    assert raw[:, 2].sum() / 3 + rd.UNBALANCE_MASS == pytest.approx(m.mass.diagonal().sum() / 3, rel=1e-14)
    assert round(m.mass.diagonal().sum() / 3, 2) == 78.07
    # SPEC §14 values to their printed digits
    for f, spec in zip(m.frequencies_hz, SPEC_FREQUENCIES_HZ):
        digits = len(str(spec).split(".")[1])
        assert abs(f - spec) <= 0.5 * 10.0 ** -digits + 1e-12
    # independent dense solve of the full 345-DOF problem (Exudyn uses sparse ARPACK)
    w = la.eigh(m.stiffness.toarray(), m.mass.toarray(), eigvals_only=True, subset_by_index=[0, 13])
    assert np.all(np.abs(w[:6]) < 1e-6 * w[6])                     # 6 rigid-body modes
    assert np.allclose(m.omega ** 2, w[6:14], rtol=1e-9, atol=0)
    assert np.abs(m.Phi.T @ m.mass @ m.Phi - np.eye(8)).max() < 1e-12


def test_craig_bampton_basis_is_ritz_rediagonalised(fem):
    """HCB basis (interfaces z = 0 and z = 0.5, RBE2): the Ritz step keeps its span, makes it
    mass-normalised with diagonal K, and its values are upper bounds of the body clamped at the
    first interface (the HCB fields vanish there), decreasing as eigenmodes are added."""
    from exudyn.FEM import HCBstaticModeSelection
    sets = [nodes.tolist() for nodes, _ in rd.support_node_sets(fem)]
    values = {}
    for n_eig in (4, 12):
        fem.ComputeHurtyCraigBamptonModes(boundaryNodesList=sets, nEigenModes=n_eig,
                                          useSparseSolver=True,
                                          computationMode=HCBstaticModeSelection.RBE2)
        Psi = fem.modeBasis["matrix"].copy()
        model = ModalModel.FromFEMinterface(fem)
        assert model.basis == "craig-bampton" and model.n_modes == 6 + n_eig
        M, K, Phi = model.mass, model.stiffness, model.Phi
        assert np.abs(Psi.T @ M @ Psi - np.eye(Psi.shape[1])).max() > 0.1   # HCB is not orthonormal
        assert np.abs(Phi.T @ M @ Phi - np.eye(model.n_modes)).max() < 1e-10
        Kr = Phi.T @ K @ Phi
        assert np.abs(Kr - np.diag(model.omega ** 2)).max() < 1e-9 * Kr.max()
        residual = Psi - Phi @ (Phi.T @ (M @ Psi))                          # same subspace
        assert np.abs(residual).max() < 1e-10 * np.abs(Psi).max()
        values[n_eig] = model.omega
    first = sets[0]
    exact, _ = fixed_interface_modes(M, K, (3 * np.asarray(first)[:, None] + np.arange(3)).ravel(), 10)
    for n_eig, omega in values.items():
        assert np.all(omega[:10] >= exact * (1 - 1e-10))
    assert np.all(values[12][:10] <= values[4][:10] * (1 + 1e-10))


# --------------------------------------------------------------------------- bad input

def test_not_abaqus_input(tmp_path):
    text = tmp_path / "mesh.inp"
    text.write_text("solid cube\n  facet normal 0 0 1\nendsolid\n")
    with pytest.raises(MeshError, match="mesh.inp.*not an Abaqus input"):
        read_abaqus_fem(text)
    binary = tmp_path / "mesh.bin"
    binary.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(MeshError, match="mesh.bin"):
        read_abaqus_fem(binary)
    with pytest.raises(MeshError, match="missing.inp.*does not exist"):
        read_abaqus_fem(tmp_path / "missing.inp")


def test_matrix_file_that_does_not_fit_the_mesh(tmp_path):
    inp = rd.data_dir() / "rotorDiscTest.inp"
    bad = tmp_path / "big.mtx"
    bad.write_text("1 1 1.0\n400 400 2.0\n")
    with pytest.raises(FEModelError, match="index 400 exceeds the mesh's 345"):
        read_abaqus_fem(inp, mass_path=bad, type_name="Instance")
    words = tmp_path / "words.mtx"
    words.write_text("row col value\n")
    with pytest.raises(FEModelError, match="words.mtx"):
        read_abaqus_fem(inp, stiffness_path=words, type_name="Instance")


def test_matrix_size_not_matching_the_mesh(fem):
    fem.massMatrix = fem.massMatrix[:300, :300]
    with pytest.raises(FEModelError, match=r"mass matrix has shape \(300, 300\).*\(345, 345\)"):
        ModalModel.FromFEMinterface(fem)


def test_nan_matrix(fem):
    fem.stiffnessMatrix = fem.stiffnessMatrix.copy()
    fem.stiffnessMatrix.data[7] = np.nan
    with pytest.raises(FEModelError, match="stiffness matrix has 1 non-finite entries"):
        ModalModel.FromFEMinterface(fem)


def test_asymmetric_matrix(fem):
    K = fem.stiffnessMatrix.tolil()
    K[0, 1] = K[0, 1] + 1e3
    fem.stiffnessMatrix = K.tocsr()
    with pytest.raises(FEModelError, match=r"stiffness matrix is not symmetric: entry \(0, 1\)"):
        ModalModel.FromFEMinterface(fem)


def test_modes_not_mass_normalised(fem):
    fem.modeBasis["matrix"] = fem.modeBasis["matrix"] * 1.5
    with pytest.raises(FEModelError, match=r"not mass-normalised: \(ΦᵀMΦ\)\[(\d), \1\] = ([0-9.e+-]+)") as err:
        ModalModel.FromFEMinterface(fem)
    # the eigensolver's round-off differs between machines: the value, not its last digits
    value = float(re.search(r"\] = ([0-9.e+-]+)", str(err.value)).group(1))
    assert value == pytest.approx(2.25, rel=1e-9)


def test_basis_with_rigid_body_modes(fem):
    fem.ComputeEigenmodes(8, excludeRigidBodyModes=0, useSparseSolver=True)
    with pytest.raises(FEModelError, match="rigid-body motion"):
        ModalModel.FromFEMinterface(fem)


def test_mode_count_above_the_basis(fem):
    with pytest.raises(ModeCountError, match="n_modes=9 outside \\[1, 8\\]"):
        ModalModel.FromFEMinterface(fem, n_modes=9)
    assert ModalModel.FromFEMinterface(fem, n_modes=3).n_modes == 3


def test_missing_matrices_and_modes():
    directory = rd.data_dir()
    mesh_only = read_abaqus_fem(directory / "rotorDiscTest.inp", type_name="Instance")
    with pytest.raises(FEModelError, match="no mass matrix"):
        ModalModel.FromFEMinterface(mesh_only)
    no_modes = read_abaqus_fem(directory / "rotorDiscTest.inp", directory / "rotorDiscTestMASS1.mtx",
                               directory / "rotorDiscTestSTIF1.mtx", type_name="Instance")
    with pytest.raises(FEModelError, match="no mode basis"):
        ModalModel.FromFEMinterface(no_modes)


# --------------------------------------------------------------------------- Exudyn's own test

@pytest.fixture(scope="module")
def exudyn_run():
    return rd.run_exudyn_rotor_disc()


def test_exudyn_test_model_reproduces_its_reference(exudyn_run):
    """Our build of Exudyn's objectFFRFreducedOrderTest gives the value Exudyn's test suite checks
    (runTestSuiteRefSol.py, 2022-03-18) within the suite's own Linux tolerance, 3e-11 absolute."""
    r = exudyn_run
    assert r["sensor"].shape == (101, 4)
    assert np.allclose(r["sensor"][:, 0], 1e-4 * np.arange(101), rtol=0, atol=1e-12)
    assert abs(r["test_result"] - rd.EXUDYN_REFERENCE_TEST_RESULT) < 3e-11
    assert r["test_result"] == 0.01 * np.abs(r["sensor"]).sum()
    # free spin, slowed only by the supports' dampers (SPEC §14: 314.1494 rad/s)
    assert rd.SPIN * (1 - 1e-4) < r["omega_z_end"] < rd.SPIN


def test_exudyn_model_node_sets_and_sensor(fem):
    X = fem.GetNodePositionsAsArray()
    for (nodes, weights), p in zip(rd.support_node_sets(fem), rd.SUPPORT_POINTS):
        assert nodes.size == 9 and np.allclose(weights, 1 / 9)
        assert np.allclose(X[nodes, 2], p[2], atol=1e-5)
        assert np.allclose(weights @ X[nodes], p, atol=1e-5)          # centred on the axis
    assert rd.sensor_node(fem) == 110 and np.allclose(X[110], rd.SENSOR_POINT)
