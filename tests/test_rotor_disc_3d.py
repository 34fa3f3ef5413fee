"""rotor-disc-3d (SPEC §14): the FNCF body on Exudyn's own FFRF test against Exudyn's ObjectFFRFreducedOrder on the
same model, the free spin against the h → 0 limit, the scenario's outputs and 3D recording, and a 2D mesh extruded
to 3D against the planar body."""
import json
import runpy
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fncf_exu.app.rotor_disc_run import run_rotor_disc
from fncf_exu.bridges import exudyn_rotor_disc as rd
from fncf_exu.errors import SettingsError
from fncf_exu.items.ramp_drive import ConstantSpin  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
STEPS = (1e-4, 5e-5, 2.5e-5)
_RUNS = {}


@pytest.fixture(scope="module")
def fem():
    return rd.rotor_disc_fem()[0]


def _run(fem, solver, h, rho=rd.SPECTRAL_RADIUS):
    key = (solver, h, rho)
    if key not in _RUNS:
        _RUNS[key] = run_rotor_disc(solver, h, rho, None, rerun=False, fem=fem)
    return _RUNS[key]


def _richardson(coarse, fine):
    return (4.0 * fine - coarse) / 3.0


def test_trajectories_agree_with_exudyn_ffrf_and_converge_at_second_order(fem):
    """Node-110 displacement, max-norm of the difference over max |x| (measured 6.1e-4, 1.5e-4, 3.8e-5:
    observed orders 2.005, 1.996)."""
    diff = []
    for h in STEPS:
        ours, theirs = (_run(fem, s, h)[0] for s in ("fncf", "exudyn-ffrf"))
        assert np.allclose(ours["t"], theirs["t"], rtol=0, atol=1e-12) and ours["t"].size == 101
        x, y = ours["sensor_displacement"], theirs["sensor_displacement"]
        diff.append(np.abs(x - y).max() / np.abs(y).max())
    assert diff[0] <= 1e-3
    orders = np.log2(np.array(diff[:-1]) / np.array(diff[1:]))
    assert np.all(np.abs(orders - 2.0) < 0.1), orders


def test_test_result_agrees_with_exudyn_ffrf_at_the_test_step(fem):
    ours, theirs = (_run(fem, s, 1e-4)[1]["test_result"] for s in ("fncf", "exudyn-ffrf"))
    assert abs(theirs - rd.EXUDYN_REFERENCE_TEST_RESULT) < 3e-11       # our FFRF run is Exudyn's test
    assert abs(ours - theirs) / theirs <= 3e-5                         # measured 1.6e-5


def test_richardson_limits_of_test_result_agree(fem):
    """Same h → 0 limit: measured 4.7e-9 relative apart; each limit's own error estimate
    |R − T(2.5e-5)| is 2.1e-6 (FNCF) and 1.1e-6 (FFRF) relative."""
    limits = {}
    for s in ("fncf", "exudyn-ffrf"):
        coarse, fine = (_run(fem, s, h)[1]["test_result"] for h in STEPS[1:])
        limits[s] = _richardson(coarse, fine)
    assert abs(limits["fncf"] - limits["exudyn-ffrf"]) / limits["exudyn-ffrf"] <= 1e-6


def test_free_spin_at_rho_one_is_at_the_h_to_zero_limit(fem):
    """ρ∞ = 1: ω_z(0.01 s) at h = 1e-4 against the limit from Exudyn's FFRF (Richardson of 5e-5 and 2.5e-5,
    own error estimate 3.6e-10 relative). Measured 1.7e-8; at ρ∞ = 0.5 it is 5.8e-5 (tools/rotor_disc_table.py)."""
    coarse, fine = (_run(fem, "exudyn-ffrf", h, 1.0)[1]["omega_z_end"] for h in STEPS[1:])
    limit = _richardson(coarse, fine)
    assert abs(limit - fine) / limit < 1e-8                              # the reference itself is converged
    ours = _run(fem, "fncf", 1e-4, 1.0)[1]
    assert ours["omega_z_start"] == rd.SPIN
    assert abs(ours["omega_z_end"] - limit) / limit <= 1e-5
    assert ours["omega_z_end"] < rd.SPIN                                # the support dampers take energy


def test_motion_reproduces_the_sensor_for_both_solvers(fem):
    """What the recording draws (frame position, rotation, modal coordinates) gives node 110's sensor."""
    from fncf_exu.app.rotor_disc_run import _run_ffrf, _run_fncf
    for run in (_run_fncf, _run_ffrf):
        model, r = run(fem, 1e-4, rd.END_TIME, rd.SPECTRAL_RADIUS)
        A = r["frame_rotation"]
        assert np.abs(np.einsum("fji,fjk->fik", A, A) - np.eye(3)).max() < 1e-9
        X = model.nodes[110]
        u = r["delta"] @ model.mode_vectors()[:, 110]
        x = r["frame_position"] + np.einsum("fij,fj->fi", A, X + u)
        assert np.abs(x - X - r["sensor"][:, 1:]).max() < 1e-12 * np.abs(X).max() + 1e-14


@pytest.fixture(scope="module")
def scenario_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("rotor-disc-3d")
    script = runpy.run_path(str(ROOT / "scenarios" / "rotor_disc_3d.py"))
    assert script["main"](["--out", str(out)]) == 0
    return out


def test_scenario_writes_summary_result_png_and_recording(scenario_run, fem):
    summary = json.loads((scenario_run / "summary.json").read_text())
    arrays = np.load(scenario_run / "result.npz")
    assert summary["scenario"] == "rotor-disc-3d" and summary["solver"] == "fncf"
    data = np.column_stack([arrays["t"], arrays["sensor_displacement"]])
    assert summary["test_result"] == rd.test_result_of(data)
    assert summary["omega_z_end"] == arrays["sensor_angular_velocity"][-1, 2]
    assert summary["wall_time_s"] > 0 and summary["max_constraint_residual"] < 1e-8
    # its own FEMinterface: ARPACK starts from a random vector, so the modes agree to round-off only, and the
    # Newton and projection refresh decisions that follow from them may differ (seen: 1e-12 exceeded)
    assert summary["test_result"] == pytest.approx(_run(fem, "fncf", 1e-4)[1]["test_result"], rel=1e-9)
    assert (scenario_run / "displacement.png").stat().st_size > 20_000
    exe = Path(sys.executable).with_name("rerun")
    done = subprocess.run([str(exe) if exe.exists() else shutil.which("rerun"), "rrd", "verify",
                           str(scenario_run / "recording.rrd")], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_recording_holds_the_deformed_surface_mesh(scenario_run, fem):
    from fncf_exu.app.recording import read_mesh_frames, read_series
    from fncf_exu.fem.modal import ModalModel
    model = ModalModel.FromFEMinterface(fem)
    summary = json.loads((scenario_run / "summary.json").read_text())
    arrays = np.load(scenario_run / "result.npz")
    surface = np.unique(model.triangles)
    times, counts, n_tri, xyz = read_mesh_frames(scenario_run / "recording.rrd", positions=True)
    assert n_tri == model.triangles.shape[0] == 208
    assert np.all(counts == surface.size) and np.allclose(times, arrays["t"], atol=1e-12)
    # first frame: the undeformed body; last: rigid motion plus the exaggerated deformation, larger than the body's
    assert np.abs(xyz[0] - model.nodes[surface]).max() < 1e-7          # rerun stores float32
    moved = xyz[-1] - model.nodes[surface]
    assert np.abs(moved).max() > 2 * np.abs(arrays["sensor_displacement"]).max()
    assert summary["scene_exaggeration"] > 1
    series = read_series(scenario_run / "recording.rrd")
    assert np.array_equal(series["sensor/displacement/y"][1], arrays["sensor_displacement"][:, 1])
    assert np.array_equal(series["sensor/angular_velocity/z"][1], arrays["sensor_angular_velocity"][:, 2])


def test_exudyn_ffrf_scenario_and_bad_input(tmp_path, fem, capsys):
    arrays, summary = run_rotor_disc("exudyn-ffrf", out_dir=tmp_path / "ffrf", fem=fem, rerun=False)
    assert summary["test_result"] == pytest.approx(_run(fem, "exudyn-ffrf", 1e-4)[1]["test_result"], rel=1e-12)
    assert "max_constraint_residual" not in summary and (tmp_path / "ffrf" / "result.npz").exists()
    with pytest.raises(SettingsError, match="'ffrf'"):
        run_rotor_disc("ffrf", out_dir=None)
    with pytest.raises(SettingsError, match="dt=3e-05"):
        run_rotor_disc("fncf", dt=3e-5, out_dir=None)
    with pytest.raises(SettingsError, match="1.5"):
        run_rotor_disc("fncf", spectral_radius=1.5, out_dir=None)
    script = runpy.run_path(str(ROOT / "scenarios" / "rotor_disc_3d.py"))
    assert script["main"](["--dt", "-1", "--out", str(tmp_path / "bad")]) == 2
    assert "dt must be finite and > 0, got -1.0" in capsys.readouterr().err


def test_table_tool(tmp_path):
    tool = runpy.run_path(str(ROOT / "tools" / "rotor_disc_table.py"))
    tool["main"](["--repeats", "1", "--out", str(tmp_path)])
    text = (tmp_path / "rotor_disc.md").read_text()
    assert text.count("\n| ") == 4 and "| 0.9 |" in text and "exudyn-ffrf median" in text


# ---- 3D sanity: a 2D mesh extruded to 3D against the planar body ---------------------------------------------


SPIN_EXTRUDE = 2 * np.pi * 50.0


def _steady_spin_deflection(model, nodes, form):
    """Pinned body driven at a constant 50 Hz from its steady state (SolveStatic), 20 steps of 1e-4 s:
    the body-frame deflection, averaged over ``nodes`` (the layers of one 2D node)."""
    import fncf_exu.system as fs
    from fncf_exu.items.sensors import SensorNodeDeflection
    mbs = fs.MainSystem()
    body = mbs.AddObject(fs.ObjectFNCF(model, form=form, initialAngularVelocity=SPIN_EXTRUDE))
    mbs.AddConstraint(fs.PinnedReference(body))
    mbs.AddConstraint(fs.PrescribedRotation(ConstantSpin(SPIN_EXTRUDE), body))
    sensors = [mbs.AddSensor(SensorNodeDeflection(p, body)) for p in nodes]
    mbs.Assemble()
    settings = fs.time_step_settings(1e-4, 2e-3)
    fs.SolveStatic(mbs, settings)
    out = fs.SolveDynamic(mbs, settings).arrays()
    return mbs.form, np.mean([out[f"sensor_{s}"] for s in sensors], axis=0)[:, :2]


@pytest.fixture(scope="module")
def extrusion_case():
    from fncf_exu.fem.modal import Material, free_free_modes
    from fncf_exu.rotor.mesher import rotor_mesh
    mesh = rotor_mesh(n_nodes=300, n_boundary=60, probe_node=10 ** 9)
    fine = rotor_mesh(n_nodes=1200, n_boundary=120, probe_node=10 ** 9)
    mat = Material(nu=0.0)      # plane stress is then exact in 3D for in-plane loads
    probe = int(np.argmax(np.linalg.norm(mesh.nodes, axis=1)))          # a paddle tip
    fine_probe = int(np.argmin(np.linalg.norm(fine.nodes - mesh.nodes[probe], axis=1)))
    assert np.allclose(fine.nodes[fine_probe], mesh.nodes[probe])
    form, planar = _steady_spin_deflection(free_free_modes(mesh, mat, n_modes=24, use_cache=False), [probe], "auto")
    assert form == "compact"
    _, finer = _steady_spin_deflection(free_free_modes(fine, mat, n_modes=24, use_cache=False), [fine_probe], "auto")
    error_2d = np.linalg.norm(finer[-1] - planar[-1]) / np.linalg.norm(planar[-1])
    return mesh, mat, probe, planar, error_2d


def _extruded_gap(case, layers):
    from fncf_exu.fem.mesh3d import extrude
    from fncf_exu.fem.modal import free_free_modes
    mesh, mat, probe, planar, _ = case
    # 60 modes: the in-plane ones up to ~20 kHz among the out-of-plane ones (which the spin does not load)
    model = free_free_modes(extrude(mesh, mat.thickness, layers), mat, n_modes=60)
    form, solid = _steady_spin_deflection(model, [layer * mesh.n_nodes + probe for layer in range(layers + 1)], "3d")
    assert form == "3d"
    assert np.abs(solid - solid[0]).max() < 1e-3 * np.abs(solid[0]).max()     # a steady state in both
    return np.linalg.norm(solid[-1] - planar[-1]) / np.linalg.norm(planar[-1])


def test_extruded_body_matches_the_planar_body_within_discretisation_error(extrusion_case):
    """ν = 0, where plane stress is exact in 3D for in-plane loads. At ν = 0.39 the 3D body is genuinely not
    in plane stress (test_fem3d.py: +3.3 % in frequency); here the same case at ν = 0.39 and 2 layers is 4.1 %
    from the planar body, against 0.71 % at ν = 0: a real 3D effect, not an error. Steady centrifugal deflection of a paddle tip
    at 50 Hz: 3D against planar 1.08 %, 0.71 %, 0.56 % at 1, 2, 4 layers, while the planar body itself
    is 3.0 % from a 4× finer planar mesh."""
    _, _, _, planar, error_2d = extrusion_case
    assert np.abs(planar - planar[0]).max() < 1e-3 * np.abs(planar[0]).max()
    gaps = [_extruded_gap(extrusion_case, layers) for layers in (1, 2, 4)]
    assert gaps[2] < gaps[1] < gaps[0] < error_2d
