"""rotor-drum: DEM contact loads mapped onto the rotor, conservation, determinism, cross-checks."""
import json

import numpy as np
import pytest

import fncf_exu.system as fs
from fncf_exu.solvers.basis import VariableBasis
from fncf_exu.rotor.cases import rotor_drum_system
from fncf_exu.app.cli import main
from fncf_exu.rotor.drum import DrumDEM, DrumSettings
from fncf_exu.coupling.dem_loads import ContactHistory, contact_history, replay_loads
from fncf_exu.bridges.exudyn import run_exudyn_ffrf
from fncf_exu.rotor.mesher import PROBE_NODE, rotor_mesh
from fncf_exu.app.run import relative_rms

T_END = 0.3          # settling, then the first 0.1 s of spin-up, when the paddles plough into the pile


@pytest.fixture(scope="module")
def history():
    return contact_history(DrumDEM(DrumSettings(seed=0)), rotor_mesh(), 1e-4, T_END)


def test_mapping_conserves_force_and_moment_every_step(history):
    mesh = rotor_mesh()
    X = mesh.nodes[history.nodes]
    nodal = history.nodal_forces
    total = nodal.sum(axis=1)
    scale = np.maximum(np.linalg.norm(history.force_body, axis=1), 1e-300)
    loaded = np.linalg.norm(history.force_body, axis=1) > 0
    assert loaded.sum() > 100
    assert np.all(np.linalg.norm(total - history.force_body, axis=1)[loaded] <= 1e-9 * scale[loaded])
    # the moment about the reference point is frame-invariant: body-frame nodal moment = world moment
    moment = np.sum(X[None, :, 0] * nodal[:, :, 1] - X[None, :, 1] * nodal[:, :, 0], axis=1)
    assert np.all(np.abs(moment - history.moment)[loaded] <= 1e-6 * np.maximum(np.abs(history.moment[loaded]), 1e-6))


def test_steps_without_rotor_contact_skip_the_mapping(history):
    assert 0 < history.mapped_steps < history.dem_steps
    assert history.mapped_steps == int(np.count_nonzero(history.n_contacts))      # one DEM step per structural step
    idle = history.n_contacts == 0
    assert np.all(history.nodal_forces[idle] == 0.0) and np.all(history.force[idle] == 0.0)


def test_sub_cycling_averages_the_dem_steps():
    """dt = 2 DEM steps: each structural load is the mean of its two DEM steps, impulse preserved."""
    fine = contact_history(DrumDEM(DrumSettings(seed=0)), rotor_mesh(), 1e-4, 0.22)
    coarse = contact_history(DrumDEM(DrumSettings(seed=0)), rotor_mesh(), 2e-4, 0.22)
    pairs = fine.force.reshape(-1, 2, 2).mean(axis=1)
    assert np.allclose(coarse.force, pairs, rtol=1e-12, atol=1e-12)
    assert coarse.dem_steps == fine.dem_steps


def test_resting_rotor_carries_part_of_the_weight(history):
    """0.1–0.2 s, rotor at rest: the rotor holds up the spheres lying on its paddles (and only pushes up)."""
    rest = (history.t > 0.1) & (history.t <= 0.2)
    weight = 72 * DrumSettings().sphere_mass * 9.81
    carried = -history.force[rest, 1].mean()         # force on the rotor points down
    assert 0.05 * weight < carried < weight


def test_contact_history_round_trip(history, tmp_path):
    history.save(tmp_path / "contact_force.npz")
    back = ContactHistory.load(tmp_path / "contact_force.npz")
    for name in ("t", "force", "moment", "n_contacts", "nodes", "nodal_forces"):
        assert np.array_equal(getattr(back, name), getattr(history, name))


def test_exudyn_ffrf_replay_matches_fncf_and_variable_matches_fixed(rotor50, history):
    model = rotor50.truncated(20)
    settings = fs.time_step_settings(1e-4, T_END)
    fixed = fs.SolveDynamic(rotor_drum_system(model, history, "compact"), settings).arrays()
    variable = fs.SolveDynamic(rotor_drum_system(model, history, "compact"), fs.time_step_settings(1e-4, T_END),
                               basis=VariableBasis(20, threshold_rel=1e-3)).arrays()
    mbs = rotor_drum_system(model, history, "compact")
    ffrf = run_exudyn_ffrf(model, mbs.drive_function, replay_loads(history), PROBE_NODE, 1e-4, T_END)
    assert relative_rms(ffrf["probe_deflection"], fixed["sensor_values"][:, 0]) < 0.01
    assert relative_rms(variable["sensor_values"][:, 0], fixed["sensor_values"][:, 0]) < 0.02


def test_cli_rotor_drum_is_deterministic_and_seed_dependent(tmp_path):
    runs = {}
    for name, seed in (("a", 0), ("b", 0), ("c", 1)):
        out = tmp_path / name
        assert main(["run", "rotor-drum", "--modes", "10", "--t-end", "0.22", "--seed", str(seed), "--no-rerun",
                     "--coupling", "one-way", "--out", str(out), "--quiet"]) == 0
        runs[name] = (np.load(out / "result.npz"), np.load(out / "contact_force.npz"),
                      json.loads((out / "summary.json").read_text()))
    a, b, c = runs["a"], runs["b"], runs["c"]
    for key in a[0].files:
        assert np.array_equal(a[0][key], b[0][key]), key
    assert not np.array_equal(a[1]["force"], c[1]["force"])
    summary = a[2]
    for key in ("dem_wall_time_s", "coupling_wall_time_s", "mean_contacts", "structure_wall_time_s"):
        assert summary[key] > 0
    assert summary["wall_time_s"] == pytest.approx(summary["dem_wall_time_s"] + summary["coupling_wall_time_s"]
                                                   + summary["structure_wall_time_s"])
    assert (tmp_path / "a" / "scene.png").stat().st_size > 20_000


def test_rotor_drum_scenario_script():
    import runpy
    from pathlib import Path
    module = runpy.run_path(str(Path(__file__).resolve().parents[1] / "scenarios" / "rotor_drum.py"))
    out, history = module["main"](["--modes", "8", "--t-end", "0.21"])
    assert out["t"].size == 2100 and np.max(out["constraint_residual"]) < 1e-10
    rest = (history.t > 0.1) & (history.t <= 0.2)
    assert np.all(np.isfinite(history.moment[rest]))
    assert np.max(np.abs(out["sensor_values"])) > 1e-6                # the resting spheres bend the paddles


def test_drum_recording_shows_the_scene(tmp_path):
    import subprocess
    import sys
    from pathlib import Path
    from fncf_exu.app.recording import count_entities
    out = tmp_path / "drum"
    assert main(["run", "rotor-drum", "--modes", "8", "--t-end", "0.1", "--out", str(out), "--quiet"]) == 0
    rrd = out / "recording.rrd"
    exe = Path(sys.executable).with_name("rerun")
    done = subprocess.run([str(exe), "rrd", "verify", str(rrd)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    frames = count_entities(rrd, "scene/spheres")
    assert frames == pytest.approx(0.1 * 60 + 1, abs=1)
    assert count_entities(rrd, "scene/contact_forces") == frames
    assert count_entities(rrd, "scene/drum") >= 1
