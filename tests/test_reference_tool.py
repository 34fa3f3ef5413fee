"""tools/reference.py: a Richardson-extrapolated, cached, dt-converged reference (short case)."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from fncf_exu.errors import SettingsError

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tool():
    spec = importlib.util.spec_from_file_location("reference_tool", ROOT / "tools" / "reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_reference_converges_at_second_order_and_is_cached(tool, tmp_path):
    argv = ["--modes", "4", "--t-end", "0.03", "--levels", "2", "4", "8", "--compare", "4e-4", "2e-4", "1e-4",
            "--out", str(tmp_path)]
    ref, rows = tool.main(argv)
    assert not ref["cached"]
    assert 1.8 < float(ref["observed_order"]) < 2.2
    # the extrapolation is far closer to the truth than its finest level
    assert float(ref["error_estimate"]) < 0.1 * ref["level_errors"][-1]
    errors = [r["error"] for r in rows]
    assert errors[0] > 3 * errors[1] > 9 * errors[2]          # second order in the compared runs too
    again, _ = tool.main(argv[:-4] + ["--out", str(tmp_path)])
    assert again["cached"] and np.array_equal(again["probe_deflection"], ref["probe_deflection"])


def test_cache_key_names_every_option_that_shapes_the_run(tool):
    base = tool._options(modes=4, t_end=0.03)
    key = tool.cache_key(base, 1e-4, (8, 16))[0]
    for change in ({"damping_ratio": 0.0}, {"rayleigh": (1.0, 0.0)}, {"initial_state": "rest"}, {"drive": "smooth"},
                   {"modes": 5}, {"t_end": 0.04}, {"spectral_radius": 0.8}):
        assert tool.cache_key(tool._options(**{"modes": 4, "t_end": 0.03, **change}), 1e-4, (8, 16))[0] != key
    assert tool.cache_key(base, 2e-4, (8, 16))[0] != key and tool.cache_key(base, 1e-4, (4, 8))[0] != key


def test_no_reference_for_the_drum(tool):
    with pytest.raises(SettingsError, match="DEM step"):
        tool.cache_key(tool._options(scenario="rotor-drum"), 1e-4, (8, 16))


def test_damped_static_start_is_within_1_percent_of_the_converged_solution(tool, tmp_path):
    """Short variant of the acceptance figure: 10 modes through the spin-up (rest, ramp, 50 ms at 100 rpm)."""
    options = tool._options(modes=10, t_end=0.35)
    ref = tool.converged_reference(options, 1e-4, (4, 8), tmp_path)
    t, x, _ = tool.probe_history(options, 1e-4)
    assert tool.error_against(ref, t, x) < 1e-2
    rest = tool._options(modes=10, t_end=0.35, initial_state="rest")
    ref_rest = tool.converged_reference(rest, 1e-4, (4, 8), tmp_path)
    t, x_rest, _ = tool.probe_history(rest, 1e-4)
    assert tool.error_against(ref_rest, t, x_rest) > 5 * tool.error_against(ref, t, x)   # the start-up ringing


@pytest.mark.slow
def test_acceptance_rotor_cyclic_50_modes_1s(tool, tmp_path):
    """Damped rotor-cyclic (ζ 0.02, static start), 50 modes, 1 s: fixed basis at dt 1e-4 within 1 % of the
    converged solution; fncf against Exudyn's FFRF body with the same D within 0.5 %, the gap shrinking."""
    options = tool._options(modes=50, t_end=1.0)
    ref = tool.converged_reference(options, 1e-4, (8, 16), tmp_path)
    gaps = {}
    for dt in (2e-4, 1e-4):
        t, ours, _ = tool.probe_history(options, dt)
        _, ffrf, _ = tool.probe_history(options, dt, solver="exudyn-ffrf")
        gaps[dt] = tool.relative_rms(ours, ffrf)
        if dt == 1e-4:
            assert tool.error_against(ref, t, ours) < 1e-2
            assert tool.error_against(ref, t, ffrf) < 1e-2
    assert gaps[1e-4] < 5e-3 and gaps[1e-4] < 0.5 * gaps[2e-4]
