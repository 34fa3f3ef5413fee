"""plate-clamped (SPEC §11, issue 8): a steel strip 0.3 m × 0.01 m × 0.01 m clamped along its edge node set
at x = 0 (fixed-interface modes, FNCF frame held by a RigidJoint), a tip force on the free end's node set.

References: Euler–Bernoulli and Timoshenko cantilever values (tests/references.py, written separately from
the scenario script's own formulas), a direct FE clamped eigen-solve and static solve of the same mesh,
and the mesh sequence ny = 4, 8, 16 (square cells) for convergence and a Richardson limit."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as la
import scipy.sparse.linalg as sla

from fncf_exu import system as fs
from fncf_exu.errors import SettingsError
from fncf_exu.fem.mesh import write_mesh, TriMesh
from fncf_exu.fem.modal import free_free_modes
from fncf_exu.multibody_plate import (PlateClamped, bending_modes, edge_weights, nodal_displacements,
                                      plate_clamped_system)
from references import cantilever_tip_deflection, euler_bernoulli_frequencies_hz, timoshenko_frequencies_hz

ROOT = Path(__file__).resolve().parents[1]
MESHES = (4, 8, 16)


def references(sc):
    mat, b, h, L = sc.material, sc.material.thickness, sc.height, sc.length
    I, A = b * h ** 3 / 12, b * h
    return {"eb": euler_bernoulli_frequencies_hz(mat.E, I, mat.rho, A, L, 3, "clamped-free"),
            "timoshenko": timoshenko_frequencies_hz(mat.E, mat.nu, mat.rho, b, h, L, 3, "clamped-free"),
            "w_eb": cantilever_tip_deflection(sc.tip_force, mat.E, I, L),
            "w_timoshenko": cantilever_tip_deflection(sc.tip_force, mat.E, I, L, nu=mat.nu, A=A)}


def solve(ny, n_modes=12, form="auto"):
    sc = PlateClamped(nx=30 * ny, ny=ny, n_modes=n_modes)
    mesh = sc.mesh()
    model = sc.model(mesh)
    mbs = plate_clamped_system(model, sc.clamped_nodes(mesh), sc.tip_nodes(mesh), (0.0, sc.tip_force), form=form)
    w2, V = fs.ComputeODE2Eigenvalues(mbs)
    bending = bending_modes(mbs, mbs.plate["body"], V)[:3]
    static = fs.SolveStaticLinear(mbs)
    tip = mbs.markers[mbs.plate["tip_marker"]].position(mbs)
    w = tip.value(static.q) - mbs.initial_value(tip)
    return {"sc": sc, "mesh": mesh, "model": model, "mbs": mbs, "w2": w2, "V": V, "bending": bending,
            "f": np.sqrt(w2[bending]) / (2 * np.pi), "w": w, "static": static}


@pytest.fixture(scope="module")
def runs():
    return {ny: solve(ny) for ny in MESHES}


def test_bending_frequencies_within_3_percent_of_euler_bernoulli_at_a_fine_mesh(runs):
    ref = references(runs[16]["sc"])
    assert runs[16]["bending"] == [0, 1, 2]                  # the 4th mode is the first axial one
    errors = {ny: runs[ny]["f"] / ref["eb"] - 1 for ny in MESHES}
    assert np.all(np.abs(errors[16]) <= 0.03), errors[16]          # measured +0.43, −0.09, −0.90 %
    worst = [np.max(np.abs(errors[ny])) for ny in MESHES]          # 7.3, 1.8, 0.90 %
    assert worst[0] > worst[1] > worst[2], worst


def test_bending_frequencies_converge_at_second_order_to_timoshenko(runs):
    """Linear triangles are stiff in bending: the error falls ~4× per halving of the cell. The limit is the
    plane-stress solution, i.e. a Timoshenko beam (shear −0.09, −0.60, −1.42 % from Euler–Bernoulli here),
    not Euler–Bernoulli."""
    ref = references(runs[16]["sc"])
    f4, f8, f16 = (runs[ny]["f"] for ny in MESHES)
    err = [f / ref["timoshenko"] - 1 for f in (f4, f8, f16)]
    assert np.all(err[0] > err[1]) and np.all(err[1] > err[2]) and np.all(err[2] > 0), err
    order = np.log2((f4 - f8) / (f8 - f16))
    assert np.all((1.8 < order) & (order < 2.2)), order             # measured 1.94
    limit = f16 + (f16 - f8) / (2 ** order - 1)                      # Richardson
    assert np.all(np.abs(limit / ref["timoshenko"] - 1) <= 1e-3), limit / ref["timoshenko"] - 1   # 2–3e-4
    assert np.all(np.abs(limit / ref["eb"] - 1) <= 0.03)


def test_static_tip_deflection_within_3_percent_and_converging(runs):
    ref = references(runs[16]["sc"])
    w = np.array([runs[ny]["w"][1] for ny in MESHES])
    err = w / ref["w_eb"] - 1
    assert abs(err[2]) <= 0.03, err                                  # measured −0.92 %
    assert abs(err[0]) > abs(err[1]) > abs(err[2]), err              # −13, −3.6, −0.92 %
    order = np.log2((w[0] - w[1]) / (w[1] - w[2]))
    assert 1.6 < order < 2.2, order                                  # measured 1.81
    limit = w[2] + (w[2] - w[1]) / (2 ** order - 1)
    # the clamp restrains the section's warping and Poisson contraction, which Timoshenko's beam does not
    assert abs(limit / ref["w_timoshenko"] - 1) <= 3e-3              # measured −1.0e-3
    for ny in MESHES:
        # no axial motion of the tip (a symmetric mesh, symmetric weights): zero to the round-off of a position
        assert abs(runs[ny]["w"][0]) <= 1e-14 * runs[ny]["sc"].length
        assert runs[ny]["static"].info["constraint_residual"] <= 1e-12


def test_fncf_equals_the_direct_fe_clamped_solution():
    """The frame is the clamp: the FNCF eigenvalues are the clamped FE ones of its modes to round-off, and
    those agree with an independent dense LAPACK solve of the clamped FE problem to within that solve's own
    round-off (ε·λ_max/λ_k: 1e-8 on the first mode at ny = 4). The static answer is Φ Φᵀ f / ω² of the modes;
    against the full FE static solve it differs only by the modal truncation."""
    r = solve(4)
    model, mbs, sc, mesh = r["model"], r["mbs"], r["sc"], r["mesh"]
    w2 = r["w2"]
    assert np.max(np.abs(w2 - model.omega ** 2)) <= 1e-14 * w2.max()
    clamped = sc.clamped_nodes(mesh)
    K, M = model.stiffness.toarray(), model.mass.toarray()
    free = np.setdiff1d(np.arange(K.shape[0]), np.concatenate([2 * clamped, 2 * clamped + 1]))
    Kf, Mf = K[np.ix_(free, free)], M[np.ix_(free, free)]
    dense, U = la.eigh(Kf, Mf, subset_by_index=[0, w2.size - 1])
    lam_max = la.eigh(Kf, Mf, eigvals_only=True, subset_by_index=[free.size - 1, free.size - 1])[0]
    assert np.all(np.abs(w2 - dense) <= 100 * np.finfo(float).eps * lam_max), np.abs(w2 - dense) / dense
    for k in range(w2.size):
        u = nodal_displacements(mbs, 0, r["V"][:, k]).ravel()
        at_clamp = np.concatenate([u[2 * clamped], u[2 * clamped + 1]])
        assert np.max(np.abs(at_clamp)) <= 1e-14 * np.abs(u).max()     # the clamp holds (null-space round-off)
        u = u[free] * np.sign(u[free] @ Mf @ U[:, k])
        assert np.max(np.abs(u - U[:, k])) <= 1e-8 * np.abs(U[:, k]).max(), k
    tip = sc.tip_nodes(mesh)
    f = np.zeros(K.shape[0])
    f[2 * tip + 1] = sc.tip_force * edge_weights(model.nodes, tip)
    modal = model.Phi @ ((model.Phi.T @ f) / model.omega ** 2)
    u_static = nodal_displacements(mbs, 0, r["static"].displacement).ravel()
    # round-off of a KKT matrix with condition ~2e10 (ω² ~ 1e10 next to unit constraint rows): measured 1.6e-12
    assert np.max(np.abs(u_static - modal)) <= 1e-10 * np.abs(modal).max()
    full = np.zeros(K.shape[0])
    full[free] = sla.spsolve(model.stiffness.tocsr()[free][:, free].tocsc(), f[free])
    w_full = edge_weights(model.nodes, tip) @ full[2 * tip + 1]
    assert abs(r["w"][1] / w_full - 1) <= 1e-3                       # 12 modes: −7e-5
    # the linearisation neglects only the frame's reaction to the deformed shape: a Newton step on the full
    # equations changes the multipliers, not the deflection
    refined = fs.SolveStaticLinear(mbs, refinementIterations=3)
    assert refined.info["static_residual_relative"] <= 1e-13
    assert np.max(np.abs(refined.q - r["static"].q)) <= 1e-12 * np.abs(r["static"].q).max()


def test_forms_agree_and_free_free_modes_are_refused():
    compact, planar = solve(4, 8, "compact"), solve(4, 8, "planar")
    assert np.max(np.abs(compact["w2"] - planar["w2"])) <= 1e-13 * compact["w2"].max()
    assert compact["w"][1] == pytest.approx(planar["w"][1], rel=1e-12)
    sc = PlateClamped(nx=60, ny=2, n_modes=4)
    mesh = sc.mesh()
    with pytest.raises(SettingsError, match="do not vanish at the clamped nodes"):
        plate_clamped_system(free_free_modes(mesh, sc.material, 4, use_cache=False), sc.clamped_nodes(mesh),
                             sc.tip_nodes(mesh), (0.0, -1.0))


def run_script(*args):
    return subprocess.run([sys.executable, str(ROOT / "scenarios" / "plate_clamped.py"), *args],
                          capture_output=True, text=True, cwd=ROOT,
                          env={**__import__("os").environ, "PYTHONPATH": str(ROOT)})


def test_scenario_script_writes_the_figures(tmp_path, runs):
    done = run_script("--ny", "4", "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    ref = references(runs[4]["sc"])
    assert np.allclose(s["bending_frequencies_hz"], runs[4]["f"], rtol=1e-10)
    assert np.allclose(s["euler_bernoulli_hz"], ref["eb"], rtol=1e-10)
    assert np.allclose(s["timoshenko_hz"], ref["timoshenko"], rtol=1e-8)
    assert s["tip_deflection_m"] == pytest.approx(runs[4]["w"][1], rel=1e-10)
    assert s["tip_deflection_euler_bernoulli_m"] == pytest.approx(ref["w_eb"], rel=1e-12)
    assert s["tip_deflection_timoshenko_m"] == pytest.approx(ref["w_timoshenko"], rel=1e-12)
    assert s["eigenvalues_vs_fe_max_abs_diff_over_max"] <= 1e-14
    assert abs(s["tip_deflection_modal_truncation_error"]) <= 1e-3
    assert s["max_constraint_residual"] <= 1e-12 and s["scenario"] == "plate-clamped"
    assert (tmp_path / "modes.png").stat().st_size > 10_000 and (tmp_path / "result.npz").exists()
    assert "bending mode" in done.stdout


def test_scenario_script_on_a_users_mesh_file(tmp_path, runs):
    """The generated plate mirrored (clamp at the right end) and written in mm: the same frequencies and
    deflection, from the node set at --clamp-x."""
    mesh = runs[4]["mesh"]
    mirrored = TriMesh(np.column_stack([0.3 - mesh.nodes[:, 0], mesh.nodes[:, 1]]) * 1e3, mesh.triangles[:, ::-1])
    path = tmp_path / "strip.vtu"
    write_mesh(mirrored, path)
    done = run_script("--mesh", str(path), "--length-unit", "mm", "--clamp-x", "300", "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["clamped_nodes"] == 5 and s["tip_nodes"] == 5 and s["length_m"] == pytest.approx(0.3, rel=1e-12)
    assert np.allclose(s["bending_frequencies_hz"], runs[4]["f"], rtol=1e-9)
    assert s["tip_deflection_m"] == pytest.approx(runs[4]["w"][1], rel=1e-9)
    bad = run_script("--mesh", str(path), "--length-unit", "mm", "--clamp-x", "123.4", "--out", str(tmp_path))
    assert bad.returncode == 2 and "no mesh node on the line" in bad.stderr
