"""The benchmark and figure scripts under tools/ run (their --quick variants) and write their outputs."""
import runpy
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def test_variable_basis_benchmark_quick(tmp_path, monkeypatch):
    module = runpy.run_path(str(ROOT / "tools" / "bench_variable_basis.py"))
    monkeypatch.chdir(tmp_path)                     # no --out: the default folder, relative to where it runs
    data = module["main"](["--quick", "--repeats", "3"])
    assert not (tmp_path / "benchmarks").exists()
    for name in ("variable_basis.json", "variable_basis.csv", "variable_basis.md", "variable_basis.png"):
        assert (tmp_path / "out" / "bench_variable_basis" / name).stat().st_size > 500
    c = data["cyclic"]
    assert len(c["walls"]["variable"]) == 3 and c["variable_error_vs_reference"] < 0.01
    # the best fixed basis is the fewest lowest modes reaching the variable basis' error against the reference
    errors, best = c["fixed_errors_vs_reference"], c["best_fixed"]
    assert errors[best] <= c["variable_error_vs_reference"]
    assert all(e > c["variable_error_vs_reference"] for m, e in errors.items() if m < best)
    predictive = [r for r in data["sweep"] if r["rule"] == "predictive" and r["energy"] == "modal"]
    errors = [r["error_vs_reference"] for r in predictive]
    counts = [r["mean_active"] for r in predictive]
    assert errors == sorted(errors, reverse=True) and counts == sorted(counts)    # thresholds 1e-2 → 1e-6
    for r in predictive:
        assert r["discarded_energy"] <= r["discard_bound"]
    drum = data["drum"][0]
    assert drum["variable_error_vs_fixed50"] < 0.01 and drum["mean_active"] < 25


def test_figure2_script(tmp_path):
    from fncf_exu.app.cli import main
    out = tmp_path / "run"
    assert main(["run", "rotor-cyclic", "--basis", "variable", "--modes", "10", "--t-end", "0.02", "--no-rerun",
                 "--out", str(out), "--quiet"]) == 0
    module = runpy.run_path(str(ROOT / "tools" / "figure2.py"))
    png = module["main"]([str(out), "--out", str(tmp_path / "fig.png")])
    assert Path(png).stat().st_size > 20_000
    assert np.load(out / "reference.npz")["probe_deflection"].shape == (200, 2)


def _load_tool(name):
    import importlib.util
    import sys
    spec = importlib.util.spec_from_file_location(name, ROOT / "tools" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module            # worker processes find run_config by module name
    spec.loader.exec_module(module)
    return module


def test_work_precision_quick_sweep_on_local_processes(tmp_path):
    tool = _load_tool("bench_work_precision")
    rows = tool.main(["--quick", "--repeats", "1", "--workers", "2", "--out", str(tmp_path)])
    for ext in ("csv", "md", "png"):
        assert (tmp_path / f"work_precision_rotor-cyclic.{ext}").stat().st_size > 500
    families = {r["family"] for r in rows}
    assert families == {"fncf-fixed", "fncf-variable-seed", "fncf-variable-predictive", "exudyn-ffrf"}
    by = {(r["family"], r["modes"], r["threshold_rel"], r["dt"]): r for r in rows}
    for dt in (2e-4, 1e-4):
        # the same physics by two codes at the same modes and dt: FNCF and Exudyn's FFRF agree closely
        assert abs(by[("fncf-fixed", 5, None, dt)]["error_vs_fixed50_same_dt"]
                   - by[("exudyn-ffrf", 5, None, dt)]["error_vs_fixed50_same_dt"]) < 2e-3
        assert by[("fncf-fixed", 50, None, dt)]["error_vs_fixed50_same_dt"] == 0.0
    # halving dt shrinks the error against the dt-converged reference
    assert by[("fncf-fixed", 50, None, 1e-4)]["error_vs_reference"] < by[("fncf-fixed", 50, None, 2e-4)]["error_vs_reference"]


def test_work_precision_tiny_sweep_on_a_dask_local_cluster(tmp_path):
    from distributed import LocalCluster
    tool = _load_tool("bench_work_precision")
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        configs = tool.configurations("rotor-cyclic", True, 0.01, {})[:3]
        from distributed import Client
        with Client(cluster.scheduler_address) as client:
            results = tool.sweep(configs, 1, client.get_executor())
    assert len(results) == 3
    for config, result in zip(configs, results):
        assert result["deflection"].shape == (round(0.01 / config["dt"]), 2) and result["wall_s"] > 0
