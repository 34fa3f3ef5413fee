"""What a new user meets (issue 13): each defect found by trying the README, and the own-body path."""
import json
import os
import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fncf_exu.app.cli import main
from fncf_exu.errors import MeshError, SettingsError

ROOT = Path(__file__).resolve().parents[1]


def _err_lines(capsys):
    return [line for line in capsys.readouterr().err.splitlines() if line.strip()]


# ---- defect 1: rotor-drum resume -------------------------------------------------------------------------
def test_drum_resume_after_an_interruption_equals_the_uninterrupted_run(tmp_path, monkeypatch, capsys):
    import fncf_exu.system as fs
    args = ["run", "rotor-drum", "--coupling", "one-way", "--modes", "10", "--t-end", "0.02", "--checkpoint-every",
            "0.01", "--no-rerun"]
    assert main(args + ["--out", str(tmp_path / "whole"), "--quiet"]) == 0
    real = fs.print_progress
    seen = {"dem_done": False}

    def interrupt(step, n_steps, t, wall):          # the DEM pass ends at step n; stop the structure after 150
        if seen["dem_done"] and step >= 150:
            raise KeyboardInterrupt
        seen["dem_done"] |= step == n_steps
        real(step, n_steps, t, wall)

    monkeypatch.setattr(fs, "print_progress", interrupt)
    cut = tmp_path / "cut"
    with pytest.raises(KeyboardInterrupt):
        main(args + ["--out", str(cut)])
    monkeypatch.setattr(fs, "print_progress", real)
    assert (cut / "checkpoint.npz").exists() and not (cut / "result.npz").exists()
    assert main(["run", "rotor-drum", "--resume", "--out", str(cut), "--quiet"]) == 0
    whole, resumed = np.load(tmp_path / "whole" / "result.npz"), np.load(cut / "result.npz")
    for key in whole.files:
        assert np.array_equal(whole[key], resumed[key], equal_nan=True), key
    assert (cut / "scene.png").stat().st_size > 20_000
    from fncf_exu.app.run import load_frames
    summary = json.loads((cut / "summary.json").read_text())
    # the DEM is not rerun on resume: the cost it had in the interrupted run is reported
    assert summary["dem_wall_time_s"] == load_frames(cut / "dem_frames.npz")[1]["dem_wall_time_s"] > 0


# ---- defect 2: the reference integrates as the run does ------------------------------------------------------
def test_variable_basis_reference_uses_the_runs_spectral_radius(tmp_path):
    import fncf_exu.system as fs
    from fncf_exu.rotor.cases import rotor_cyclic_system
    from fncf_exu.rotor.model import rotor_modal_model
    from fncf_exu.app.run import relative_rms
    out = tmp_path / "v"
    assert main(["run", "rotor-cyclic", "--basis", "variable", "--modes", "10", "--t-end", "0.05",
                 "--spectral-radius", "0.5", "--damping-ratio", "0", "--initial-state", "rest", "--no-rerun", "--out", str(out), "--quiet"]) == 0
    reference = np.load(out / "reference.npz")["probe_deflection"]
    model = rotor_modal_model(10)
    direct = {}
    for rho in (0.5, 0.9):
        s = fs.time_step_settings(1e-4, 0.05)
        s.timeIntegration.generalizedAlpha.spectralRadius = rho
        direct[rho] = fs.SolveDynamic(rotor_cyclic_system(model, "auto"), s).arrays()["sensor_values"][:, 0]
    assert not np.array_equal(direct[0.5], direct[0.9])          # ρ∞ matters here, so the check can fail
    assert np.array_equal(reference, direct[0.5])
    summary = json.loads((out / "summary.json").read_text())
    variable = np.load(out / "result.npz")["probe_deflection"]
    assert summary["probe_error_vs_fixed"] == relative_rms(variable, direct[0.5])


def test_reference_options_change_only_the_basis():
    from dataclasses import asdict
    from fncf_exu.app.run import RunOptions, reference_options
    options = RunOptions(basis="variable", threshold_rel=1e-2, hysteresis=5.0, spectral_radius=0.6, dt=2e-4,
                         modes=12, material="steel", checkpoint_every=0.01)
    ref = reference_options(options)
    ref.validate()
    changed = {k for k, v in asdict(ref).items() if asdict(options)[k] != v}
    # basis-only options go back to their defaults; the reference writes no checkpoint or recording of its own
    assert changed == {"basis", "threshold_rel", "hysteresis", "checkpoint_every", "rerun"}


# ---- defect 3: unwritable output folder ----------------------------------------------------------------
def _read_only_dir(tmp_path):
    if os.geteuid() != 0:
        d = tmp_path / "ro"
        d.mkdir()
        d.chmod(0o555)
        return d / "out"
    if Path("/sys").is_dir() and not os.access("/sys", os.W_OK | os.X_OK) or _sys_is_read_only():
        return Path("/sys/fncf-exu-test-out")          # root ignores modes; sysfs refuses new entries
    pytest.skip("no read-only folder available to root here")


def _sys_is_read_only():
    try:
        os.mkdir("/sys/fncf-exu-probe")
    except OSError:
        return True
    os.rmdir("/sys/fncf-exu-probe")
    return False


@pytest.mark.parametrize("case", ["file-in-path", "read-only"])
@pytest.mark.parametrize("command", [["run", "rotor-cyclic", "--modes", "4", "--t-end", "0.01"],
                                     ["modes", "--modes", "4"]])
def test_unwritable_output_folder_is_one_line_and_exit_2_before_computing(tmp_path, capsys, case, command):
    if case == "file-in-path":
        (tmp_path / "a-file").write_text("x")
        out = tmp_path / "a-file" / "out"
    else:
        out = _read_only_dir(tmp_path)
    assert main(command + ["--out", str(out)]) == 2
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert len(lines) == 1 and "cannot write to the output folder" in lines[0] and str(out) in lines[0]
    assert captured.out == ""                                        # nothing was computed or reported


# ---- defect 4: unreadable mesh --------------------------------------------------------------------------
def test_garbage_mesh_is_a_mesh_error(tmp_path, capsys):
    from fncf_exu.fem.mesh import read_mesh
    garbage = tmp_path / "garbage.msh"
    garbage.write_text("this is not a mesh\n\n")
    with pytest.raises(MeshError, match="garbage.msh"):
        read_mesh(garbage)
    capsys.readouterr()
    assert main(["modes", "--mesh", str(garbage), "--out", str(tmp_path / "o")]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = [line for line in captured.err.splitlines()]
    assert len(lines) == 1 and lines[0].startswith("fncf-exu: error: MeshError: cannot read mesh file")


# ---- defect 5: tools write to out/, the committed results only on request --------------------------------
def _committed_digest():
    import hashlib
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted((ROOT / "benchmarks").iterdir())}


@pytest.mark.parametrize("tool", ["bench_variable_basis", "bench_work_precision", "bench_drum"])
def test_tools_refuse_to_put_quick_results_into_the_committed_benchmarks(tool):
    module = runpy.run_path(str(ROOT / "tools" / f"{tool}.py"))
    before = _committed_digest()
    quick = ["--t-end", "0.05"] if tool == "bench_drum" else ["--quick"]
    with pytest.raises(SettingsError, match="committed"):
        module["main"](quick + ["--update-committed"])
    with pytest.raises(SettingsError, match="exclude each other"):
        module["main"](["--update-committed", "--out", "x"])
    assert _committed_digest() == before


def test_tool_default_output_is_out_not_benchmarks(tmp_path, monkeypatch):
    from fncf_exu.app.tooling import COMMITTED, add_output_options, output_dir
    import argparse
    monkeypatch.chdir(tmp_path)
    p = argparse.ArgumentParser()
    add_output_options(p, "bench_x")
    assert output_dir(p.parse_args([]), "bench_x") == Path("out") / "bench_x"
    assert output_dir(p.parse_args(["--update-committed"]), "bench_x") == COMMITTED == ROOT / "benchmarks"
    assert not (tmp_path / "benchmarks").exists()


# ---- defect 6: figure2.py on a fixed-basis folder --------------------------------------------------------
def test_figure2_on_a_fixed_basis_folder_says_why(tmp_path):
    out = tmp_path / "fixed"
    assert main(["run", "rotor-cyclic", "--modes", "4", "--t-end", "0.01", "--no-rerun", "--out", str(out),
                 "--quiet"]) == 0
    module = runpy.run_path(str(ROOT / "tools" / "figure2.py"))
    with pytest.raises(SettingsError, match="no reference.npz .it ran the fixed basis"):
        module["main"]([str(out)])
    done = subprocess.run([sys.executable, str(ROOT / "tools" / "figure2.py"), str(tmp_path / "nothing")],
                          capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1 and "not a run folder" in done.stderr


# ---- defect 7: options that do nothing ---------------------------------------------------------------------
@pytest.mark.parametrize("extra, named", [
    (["--threshold-rel", "1e-3"], "--threshold-rel"),
    (["--hysteresis", "10"], "--hysteresis"),                     # the default value, given explicitly
    (["--no-reference"], "--no-reference"),
    (["--seed", "0"], "--seed"),
    (["--dem-dt", "5e-5"], "--dem-dt"),
    (["--no-rerun", "--exaggeration", "50"], "--exaggeration"),
    (["--solver", "exudyn-ffrf", "--checkpoint-every", "0.005"], "--checkpoint-every"),
])
def test_options_that_do_nothing_are_rejected_by_name(tmp_path, capsys, extra, named):
    assert main(["run", "rotor-cyclic", "--modes", "4", "--t-end", "0.01", "--out", str(tmp_path), "--quiet"]
                + extra) == 2
    lines = _err_lines(capsys)
    assert len(lines) == 1 and f"{named} does nothing here" in lines[0]
    assert not (tmp_path / "result.npz").exists()


def test_inert_options_are_rejected_by_the_library_too():
    from fncf_exu.app.run import RunOptions
    with pytest.raises(SettingsError, match="--seed does nothing here: it applies only to rotor-drum"):
        RunOptions(seed=3).validate()
    RunOptions(scenario="rotor-drum", seed=3).validate()


def test_resume_rejects_options_it_would_ignore(tmp_path, capsys):
    assert main(["run", "rotor-cyclic", "--resume", "--t-end", "2", "--out", str(tmp_path)]) == 2
    assert "--t-end cannot change them" in capsys.readouterr().err


# ---- defects 8 and 9: the scene ----------------------------------------------------------------------------
def test_capped_exaggeration_is_reported_and_ffrf_drum_draws_the_scene(tmp_path, capsys):
    from fncf_exu.rotor.model import rotor_modal_model
    from fncf_exu.rotor.mesher import PROBE_NODE
    out = tmp_path / "ffrf"
    assert main(["run", "rotor-drum", "--coupling", "one-way", "--solver", "exudyn-ffrf", "--modes", "6", "--t-end", "0.02",
                 "--exaggeration", "1e6", "--no-rerun", "--out", str(out), "--quiet"]) == 0
    stdout = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    cap = 0.1 * 0.125 / summary["probe_deflection_max_m"]
    assert summary["scene_exaggeration"] == pytest.approx(cap, rel=1e-12)
    assert f"note: --exaggeration 1e+06 reduced to {cap:.3g}" in stdout
    assert (out / "scene.png").stat().st_size > 20_000
    # the scene draws Exudyn's modal coordinates on the same Φ: they reproduce the measured probe deflection
    from fncf_exu.bridges.exudyn import run_exudyn_ffrf
    from fncf_exu.coupling.dem_loads import ContactHistory, replay_loads
    from fncf_exu.rotor.cases import rotor_drum_system
    model = rotor_modal_model(6)
    history = ContactHistory.load(out / "contact_force.npz")
    ffrf = run_exudyn_ffrf(model, rotor_drum_system(model, history).drive_function, replay_loads(history),
                           PROBE_NODE, 1e-4, 0.02)
    probe = ffrf["modal_coordinates"] @ model.Phi[2 * PROBE_NODE:2 * PROBE_NODE + 2].T
    assert np.max(np.abs(probe - ffrf["probe_deflection"])) <= 1e-9 * np.max(np.abs(ffrf["probe_deflection"]))


# ---- defect 10: the drum script before the steady spin ----------------------------------------------------------
def test_rotor_drum_script_short_run_prints_no_nan(capsys):
    module = runpy.run_path(str(ROOT / "scenarios" / "rotor_drum.py"))
    module["main"](["--modes", "6", "--t-end", "0.05"])
    out = capsys.readouterr().out
    assert "nan" not in out and "no mean drive torque (the steady spin starts at 0.4 s" in out


# ---- polish -------------------------------------------------------------------------------------------------------
def test_help_shows_every_default_and_the_unit_of_every_number():
    from fncf_exu.app.cli import _parser
    parser = _parser()
    subs = parser._subparsers._group_actions[0].choices
    for name in ("run", "modes"):
        formatter = subs[name].formatter_class(prog=name)
        for action in subs[name]._actions:
            if not action.option_strings or action.dest == "help":
                continue
            text = formatter._get_help_string(action)
            assert "%(default)s" in text, (name, action.dest)
            if action.type is float:
                assert "[" in text, (name, action.dest)           # a unit in brackets
    done = subprocess.run([sys.executable, "-m", "fncf_exu.app.cli", "run", "--help"], capture_output=True,
                          text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert "time step [s] (default: 0.0001)" in " ".join(done.stdout.split())


def test_summary_names_carry_units(tmp_path):
    out = tmp_path / "v"
    assert main(["run", "rotor-cyclic", "--basis", "variable", "--modes", "6", "--t-end", "0.02", "--no-rerun",
                 "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    counts = {"modes", "steps", "mesh_nodes", "mesh_triangles", "probe_node", "newton_iterations", "factorizations",
              "reactivations", "deactivations", "dem_steps"}
    for key, value in summary.items():
        if isinstance(value, (int, float)) and not isinstance(value, bool) and key not in counts:
            assert key.endswith(("_s", "_m", "_j", "_hz", "_hz_first")) or key in summary["units"], key
    assert summary["units"]["probe_deflection_max_m"] == "m"
    arrays = np.load(out / "result.npz")
    assert summary["probe_deflection_max_m"] == np.max(np.linalg.norm(arrays["probe_deflection"], axis=1))


def test_material_option_scales_the_frequencies(tmp_path, capsys):
    # four times the density: every frequency halves exactly (same E, nu, thickness)
    assert main(["modes", "--modes", "4", "--out", str(tmp_path / "a")]) == 0
    assert main(["modes", "--modes", "4", "--material", "2.5e9,0.39,4560,0.02", "--out", str(tmp_path / "b")]) == 0
    fa, fb = (np.load(tmp_path / d / "modes.npz")["frequencies_hz"] for d in "ab")
    assert np.allclose(fb, 0.5 * fa, rtol=1e-8)
    capsys.readouterr()
    assert main(["modes", "--material", "unobtainium", "--out", str(tmp_path / "c")]) == 2
    assert "MaterialError: material 'unobtainium'" in capsys.readouterr().err


# ---- one's own body ---------------------------------------------------------------------------------------------
BETA_L = np.array([4.730041, 7.853205, 10.995608])


@pytest.fixture(scope="module")
def plates(tmp_path_factory):
    import skfem
    from fncf_exu.fem.mesh import TriMesh, orient_ccw, write_mesh
    d = tmp_path_factory.mktemp("plates")
    m = skfem.MeshTri.init_tensor(np.linspace(0, 1.0, 501), np.linspace(0, 0.02, 9))     # 1 m × 20 mm
    nodes = m.p.T.copy()
    write_mesh(TriMesh(nodes, orient_ccw(nodes, m.t.T)), d / "plate_m.vtu")
    write_mesh(TriMesh(1e3 * nodes, orient_ccw(nodes, m.t.T)), d / "plate_mm.vtu")
    return d


def test_length_unit_check_of_a_user_mesh(plates):
    from fncf_exu.fem.mesh import MeshUnitsWarning, read_mesh
    with pytest.warns(MeshUnitsWarning, match=r"spans 1000 m × 20 m with its coordinates taken in m"):
        as_m = read_mesh(plates / "plate_mm.vtu")
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error", MeshUnitsWarning)
        as_mm = read_mesh(plates / "plate_mm.vtu", length_unit="mm")
        metres = read_mesh(plates / "plate_m.vtu")
    assert np.allclose(as_mm.nodes, metres.nodes, rtol=0, atol=1e-15) and np.ptp(as_m.nodes[:, 0]) == 1000.0


def test_own_body_plate_in_m_and_in_mm(plates, tmp_path, capsys):
    from fncf_exu.fem.modal import Material
    script = runpy.run_path(str(ROOT / "scenarios" / "own_mesh.py"))
    common = ["--material", "steel", "--modes", "12", "--t-end", "0.25", "--no-rerun", "--quiet"]
    model, result, summary = script["main"]([str(plates / "plate_m.vtu"), "--pin", "0,0.01",
                                             "--load", "1,0.01,0,10,2", "--out", str(tmp_path / "m")] + common)
    # free-free in-plane bending of a 1 m × 20 mm steel strip: Euler-Bernoulli (this mesh: within 3 %)
    mat = Material(210e9, 0.3, 7850.0, 0.02)
    beam = BETA_L ** 2 * np.sqrt(mat.E * 0.02 ** 2 / (12 * mat.rho))
    assert np.all(np.abs(model.omega[:3] / beam - 1) < 0.03)
    # a 2 Hz load (f/f1 = 0.018) is quasi-static: at its peak the tip follows the modal static solution
    node = summary["probe_node"]
    f = np.zeros(model.Phi.shape[0])
    f[2 * node + 1] = 10.0
    static = model.Phi[2 * node + 1] @ ((model.Phi.T @ f) / model.omega ** 2)
    peak = result.arrays()["sensor_values"][-1, 0, 1]
    assert abs(peak / static - 1) < 1e-3           # dynamic amplification (f/f1)² ≈ 3.4e-4
    for name in ("modes.npz", "modes.png", "result.npz", "summary.json", "deflection.png"):
        assert (tmp_path / "m" / name).stat().st_size > 500
    capsys.readouterr()
    # the same plate in mm: read as mm it gives the same body; read as m it warns, naming the extent
    model_mm, _, _ = script["main"]([str(plates / "plate_mm.vtu"), "--length-unit", "mm", "--pin", "0,10",
                                     "--load", "1000,10,0,10,2", "--out", str(tmp_path / "mm")] + common)
    assert np.allclose(model_mm.frequencies_hz, model.frequencies_hz, rtol=1e-9)
    assert "warning" not in capsys.readouterr().err
    script["main"]([str(plates / "plate_mm.vtu"), "--pin", "0,10", "--load", "1000,10,0,10,2",
                    "--out", str(tmp_path / "wrong")] + common[:4] + ["--t-end", "0.001", "--no-rerun", "--quiet"])
    err = capsys.readouterr().err
    assert "own_mesh.py: warning: mesh" in err and "spans 1000 m × 20 m" in err


def test_readme_python_blocks_run(tmp_path, monkeypatch):
    import re
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)
    assert blocks
    monkeypatch.chdir(tmp_path)
    for block in blocks:
        exec(compile(block, "README.md", "exec"), {})
