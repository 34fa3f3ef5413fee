"""Checkpoints and --resume: a resumed run continues exactly where the checkpoint left it."""
import json

import numpy as np
import pytest

import fncf_exu.system as fs
from fncf_exu.solvers.basis import VariableBasis
from fncf_exu.rotor.cases import rotor_cyclic_system
from fncf_exu.app.cli import main
from fncf_exu.errors import SettingsError


def test_resume_reproduces_the_uninterrupted_run(rotor50, tmp_path):
    def settings():
        return fs.time_step_settings(1e-4, 0.35)
    full = fs.SolveDynamic(rotor_cyclic_system(rotor50, "compact"), settings(), basis=VariableBasis(50, threshold_rel=1e-3))
    s = settings()
    s.checkpointEvery, s.checkpointFile = 0.1, str(tmp_path / "ck.npz")
    fs.SolveDynamic(rotor_cyclic_system(rotor50, "compact"), s, basis=VariableBasis(50, threshold_rel=1e-3))
    meta = json.loads(str(np.load(tmp_path / "ck.npz")["meta"]))
    assert 3000 <= meta["completed"] < 3500                # the last checkpoint before the end
    resumed = fs.SolveDynamic(rotor_cyclic_system(rotor50, "compact"), settings(),
                              basis=VariableBasis(50, threshold_rel=1e-3), resume=tmp_path / "ck.npz")
    a, b = full.arrays(), resumed.arrays()
    assert resumed.info["resumed_from_step"] == meta["completed"]
    assert np.array_equal(a["active_modes"], b["active_modes"])
    assert np.max(np.abs(a["sensor_values"] - b["sensor_values"])) <= 1e-12 * np.max(np.abs(a["sensor_values"]))
    assert full.info["reactivations"] == resumed.info["reactivations"]


def test_resume_refuses_a_different_run(rotor50, rotor10, tmp_path):
    s = fs.time_step_settings(1e-4, 0.05)
    s.checkpointEvery, s.checkpointFile = 0.02, str(tmp_path / "ck.npz")
    fs.SolveDynamic(rotor_cyclic_system(rotor10, "compact"), s)
    with pytest.raises(SettingsError, match="has modes=10, this run has 50"):
        fs.SolveDynamic(rotor_cyclic_system(rotor50, "compact"), fs.time_step_settings(1e-4, 0.05),
                        resume=tmp_path / "ck.npz")
    with pytest.raises(SettingsError, match="has n_steps=500, this run has 1000"):
        fs.SolveDynamic(rotor_cyclic_system(rotor10, "compact"), fs.time_step_settings(1e-4, 0.1),
                        resume=tmp_path / "ck.npz")


def test_cli_checkpoint_and_resume(tmp_path):
    out = tmp_path / "run"
    args = ["run", "rotor-cyclic", "--modes", "8", "--t-end", "0.03", "--checkpoint-every", "0.01", "--no-rerun",
            "--out", str(out), "--quiet"]
    assert main(args) == 0
    first = np.load(out / "result.npz")["probe_deflection"]
    assert main(["run", "rotor-cyclic", "--resume", "--out", str(out), "--quiet"]) == 0
    again = np.load(out / "result.npz")["probe_deflection"]
    assert np.max(np.abs(first - again)) <= 1e-12 * np.max(np.abs(first))
    assert main(["run", "rotor-cyclic", "--resume", "--out", str(tmp_path / "empty"), "--quiet"]) == 2


def test_bad_checkpoint_settings(rotor10):
    s = fs.time_step_settings(1e-4, 0.01)
    s.checkpointEvery = 0.005
    with pytest.raises(SettingsError, match="needs settings.checkpointFile"):
        fs.SolveDynamic(rotor_cyclic_system(rotor10, "compact"), s)
    s.checkpointEvery = -1.0
    with pytest.raises(SettingsError, match="checkpointEvery must be finite and >= 0 s, got -1.0"):
        fs.SolveDynamic(rotor_cyclic_system(rotor10, "compact"), s)
