"""The rerun recording: it verifies with rerun's own tool and holds the run's values."""
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fncf_exu.app.cli import main
from fncf_exu.app.recording import boundary_loops, count_entities, read_series


@pytest.fixture(scope="module")
def variable_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("variable")
    assert main(["run", "rotor-cyclic", "--basis", "variable", "--modes", "20", "--t-end", "0.05",
                 "--out", str(out), "--quiet"]) == 0
    return out


def _rerun_cli():
    exe = Path(sys.executable).with_name("rerun")
    return str(exe) if exe.exists() else shutil.which("rerun")


def test_recording_passes_rerun_verify(variable_run):
    done = subprocess.run([_rerun_cli(), "rrd", "verify", str(variable_run / "recording.rrd")],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "verified without error" in done.stdout + done.stderr


def test_recorded_series_equal_the_result_arrays(variable_run):
    arrays = np.load(variable_run / "result.npz")
    series = read_series(variable_run / "recording.rrd")
    t = arrays["t"]

    def at(times):
        return np.searchsorted(t, times - 1e-9)

    for k in (0, 3, 19):
        times, values = series[f"energy/mode/{k}"]
        assert times.size >= t.size // 5
        assert np.allclose(values, arrays["mode_energy"][at(times), k], rtol=0, atol=0)
    times, values = series["probe/x"]
    assert times.size == t.size and np.array_equal(values, arrays["probe_deflection"][:, 0])
    times, values = series["energy/flexible"]
    assert np.array_equal(values, arrays["flexible_energy"])
    # the held active count, sampled at its change points, reproduces n_active at every step
    times, values = series["modes/active_count"]
    held = values[np.searchsorted(times, t + 1e-12, side="right") - 1]
    assert np.array_equal(held, arrays["n_active"])
    times, values = series["modes/active/2"]
    held = values[np.searchsorted(times, t + 1e-12, side="right") - 1]
    assert np.array_equal(held.astype(bool), arrays["active_modes"][:, 2])


def test_scene_is_logged_at_the_frame_rate(variable_run):
    frames = count_entities(variable_run / "recording.rrd", "scene/rotor")
    assert frames == pytest.approx(0.05 * 60 + 1, abs=1)


def test_recording_cost_is_reported(variable_run):
    summary = json.loads((variable_run / "summary.json").read_text())
    assert summary["recording_time_s"] > 0
    assert (variable_run / "figure2.png").stat().st_size > 20_000


def test_no_rerun_writes_no_recording(tmp_path):
    assert main(["run", "rotor-cyclic", "--modes", "4", "--t-end", "0.005", "--no-rerun", "--out", str(tmp_path),
                 "--quiet"]) == 0
    assert not (tmp_path / "recording.rrd").exists()


def test_boundary_loops_of_the_rotor(rotor10):
    loops = boundary_loops(rotor10.triangles)
    assert len(loops) == 2                                   # the outline and the bore
    assert sum(len(loop) - 1 for loop in loops) == 136      # SPEC §1: 136 boundary nodes
    radii = [np.hypot(*rotor10.nodes[loop].T) for loop in loops]
    bore = int(np.argmin([r.max() for r in radii]))
    assert np.allclose(radii[bore], 0.010, rtol=1e-9)        # the bore loop lies on r = 10 mm
    assert radii[1 - bore].max() > 0.12                      # the outline reaches the paddle tips
