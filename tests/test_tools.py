"""The benchmark and figure scripts under tools/ run (their --quick variants) and write their outputs."""
import runpy
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def test_variable_basis_benchmark_quick(tmp_path):
    module = runpy.run_path(str(ROOT / "tools" / "bench_variable_basis.py"))
    speed, rows = module["main"](["--quick", "--repeats", "3", "--out", str(tmp_path)])
    for name in ("variable_basis.csv", "variable_basis.md", "variable_basis.png"):
        assert (tmp_path / name).stat().st_size > 500
    assert len(speed["ratios"]) == 3 and speed["error"] < 0.01
    predictive = [r for r in rows if r["rule"] == "predictive" and r["energy"] == "modal"]
    errors = [r["error"] for r in predictive]
    counts = [r["mean_active"] for r in predictive]
    assert errors == sorted(errors, reverse=True) and counts == sorted(counts)    # thresholds 1e-2 → 1e-6
    for r in predictive:
        assert r["discarded_energy"] <= r["discard_bound"]


def test_figure2_script(tmp_path):
    from fncf_exu.cli import main
    out = tmp_path / "run"
    assert main(["run", "rotor-cyclic", "--basis", "variable", "--modes", "10", "--t-end", "0.02", "--no-rerun",
                 "--out", str(out), "--quiet"]) == 0
    module = runpy.run_path(str(ROOT / "tools" / "figure2.py"))
    png = module["main"]([str(out), "--out", str(tmp_path / "fig.png")])
    assert Path(png).stat().st_size > 20_000
    assert np.load(out / "reference.npz")["probe_deflection"].shape == (200, 2)
