"""The command line and the scenario scripts, run for real on short horizons."""
import json
import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fncf_exu.app.cli import main

ROOT = Path(__file__).resolve().parents[1]
RESULT_KEYS = {"t", "probe_deflection", "n_active", "active_modes", "mode_energy", "flexible_energy",
               "constraint_residual"}
SUMMARY_KEYS = {"scenario", "solver", "form", "basis", "modes", "dt_s", "t_end_s", "steps", "mesh_nodes",
                "mesh_triangles", "wall_time_s", "setup_time_s", "newton_iterations", "factorizations",
                "max_constraint_residual", "mean_active_modes", "probe_node", "probe_deflection_max_m", "versions",
                "units", "material"}


@pytest.mark.parametrize("solver", ["fncf", "exudyn-fncf", "exudyn-ffrf"])
def test_run_writes_results_summary_and_plot(tmp_path, solver):
    out = tmp_path / solver
    assert main(["run", "rotor-cyclic", "--solver", solver, "--modes", "6", "--t-end", "0.02",
                 "--out", str(out), "--quiet"]) == 0
    arrays = np.load(out / "result.npz")
    summary = json.loads((out / "summary.json").read_text())
    assert set(arrays.files) == RESULT_KEYS
    assert SUMMARY_KEYS <= set(summary)
    n = 200
    assert arrays["t"].shape == (n,) and arrays["probe_deflection"].shape == (n, 2)
    assert arrays["active_modes"].shape == (n, 6) and arrays["mode_energy"].shape == (n, 6)
    assert summary["mesh_nodes"] == 848 and summary["mesh_triangles"] == 1560
    assert summary["form"] == ("ffrf" if solver == "exudyn-ffrf" else "compact")
    assert summary["steps"] == n and summary["probe_node"] == 430
    assert summary["probe_deflection_max_m"] == pytest.approx(np.max(np.linalg.norm(arrays["probe_deflection"], axis=1)))
    assert (out / "deflection.png").stat().st_size > 10_000


def test_run_rejects_bad_input_with_a_clear_message(tmp_path, capsys):
    assert main(["run", "rotor-cyclic", "--dt=-1e-4", "--t-end", "0.01", "--out", str(tmp_path)]) == 2
    assert "SettingsError: time step dt must be finite and > 0, got -0.0001" in capsys.readouterr().err
    assert main(["run", "rotor-cyclic", "--modes", "5000", "--out", str(tmp_path)]) == 2
    assert "ModeCountError" in capsys.readouterr().err


def test_modes_command(tmp_path):
    assert main(["modes", "--modes", "8", "--out", str(tmp_path)]) == 0
    data = np.load(tmp_path / "modes.npz")
    assert data["Phi"].shape == (2 * 848, 8) and data["triangles"].shape == (1560, 3)
    assert 250 < data["frequencies_hz"][0] < 350          # SPEC §1: about 297 Hz on a similar mesh
    assert (tmp_path / "modes.png").stat().st_size > 10_000


def test_modes_command_reads_a_user_mesh(tmp_path):
    import skfem
    from fncf_exu.fem.mesh import TriMesh, orient_ccw, write_mesh
    m = skfem.MeshTri.init_tensor(np.linspace(0, 0.2, 21), np.linspace(0, 0.02, 4))
    write_mesh(TriMesh(m.p.T.copy(), orient_ccw(m.p.T, m.t.T)), tmp_path / "plate.vtu")
    assert main(["modes", "--modes", "4", "--mesh", str(tmp_path / "plate.vtu"), "--out", str(tmp_path / "o")]) == 0
    assert np.load(tmp_path / "o" / "modes.npz")["Phi"].shape == (2 * 84, 4)


def test_console_entry_point_is_installed():
    done = subprocess.run([sys.executable, "-m", "fncf_exu.app.cli", "--help"], capture_output=True, text=True)
    assert done.returncode == 0 and "run" in done.stdout and "modes" in done.stdout


def test_rotor_cyclic_scenario_script():
    module = runpy.run_path(str(ROOT / "scenarios" / "rotor_cyclic.py"))
    out = module["main"](["--modes", "8", "--t-end", "0.01"])
    assert out["t"].size == 100
    assert np.max(out["constraint_residual"]) < 1e-10
    assert np.max(np.abs(out["sensor_values"])) > 1e-6      # the paddle loads deflect the probe
