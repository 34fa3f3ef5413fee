"""Work-precision: stepping wall time against probe error, for every method family, on one case.

    python tools/bench_work_precision.py [--scenario rotor-cyclic|rotor-drum] [--quick]
                                         [--repeats 3] [--workers 2] [--scheduler ADDRESS]
                                         [--out DIR | --update-committed]

Reference: FNCF, fixed 50-mode basis, dt = 1.25e-5. Configurations: FNCF fixed m ∈ {5, 10, 20, 50};
FNCF variable basis, seed and default (predictive) rules, threshold_rel 1e-2 … 1e-8; Exudyn
``ObjectFFRFreducedOrder`` m ∈ {5, 10, 20, 50}; each at dt ∈ {4e-4, 2e-4, 1e-4}. Each configuration runs
``--repeats`` times, interleaved (repeat-major submission), and its median stepping wall time is kept.
rotor-drum replays one recorded contact history (piecewise constant per DEM step, averaged over
coarser steps), so every configuration sees the same loads.

Runs go through a standard executor: local processes by default, or a dask.distributed cluster
(``--scheduler ADDRESS``) for sweeps that outgrow one machine. Timings from parallel workers share
the machine, so compare them as ratios within one sweep.
Writes ``work_precision_<scenario>.csv``, ``.md`` and ``.png`` in ``--out`` (default out/bench_work_precision);
``--update-committed`` replaces the committed ones in benchmarks/.
"""
import argparse
import csv
import statistics
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

REF_DT = 1.25e-5


def case(scenario, history_path, model, form="compact"):
    """(make_system(model), loads for Exudyn, drive) of a scenario."""
    from fncf_exu.rotor.cases import rotor_cyclic_system, rotor_drum_system
    if scenario == "rotor-cyclic":
        mbs = rotor_cyclic_system(model, form)
        return (lambda: rotor_cyclic_system(model, form)), mbs.load_list, mbs.drive_function
    from fncf_exu.coupling.dem_loads import ContactHistory, replay_loads
    history = ContactHistory.load(history_path)
    mbs = rotor_drum_system(model, history, form)
    return (lambda: rotor_drum_system(model, history, form)), replay_loads(history), mbs.drive_function


def resample(history_path, dt, out_path):
    """The contact history on a grid of step dt: repeated on finer grids, averaged on coarser ones
    (the impulse per unit time is kept either way)."""
    from fncf_exu.coupling.dem_loads import ContactHistory
    h = ContactHistory.load(history_path)
    dt0 = h.t[0]
    t_end = h.t[-1]
    n = int(round(t_end / dt))
    t = dt * np.arange(1, n + 1)
    if dt <= dt0:
        rows = np.minimum(np.ceil(t / dt0 - 1e-9).astype(int) - 1, h.t.size - 1)
        take = lambda x: x[rows]
    else:
        k = int(round(dt / dt0))
        take = lambda x: x.reshape((n, k) + x.shape[1:]).mean(axis=1)
    ContactHistory(t=t, force=take(h.force), moment=take(h.moment), n_contacts=take(h.n_contacts), nodes=h.nodes,
                   nodal_forces=take(h.nodal_forces), force_body=take(h.force_body)).save(out_path)
    return out_path


def run_config(config):
    """One configuration, one repeat: {wall_s, deflection, t} (module-level: picklable for any executor)."""
    import fncf_exu.system as fs
    from fncf_exu.solvers.basis import VariableBasis
    from fncf_exu.rotor.model import rotor_modal_model
    from fncf_exu.rotor.mesher import PROBE_NODE
    model = rotor_modal_model(50).truncated(config["modes"])
    make, loads, drive = case(config["scenario"], config.get("history"), model)
    dt, t_end = config["dt"], config["t_end"]
    if config["family"] == "exudyn-ffrf":
        from fncf_exu.bridges.exudyn import run_exudyn_ffrf
        out = run_exudyn_ffrf(model, drive, loads, PROBE_NODE, dt, t_end)
        return {"wall_s": out["wall_time_s"], "deflection": out["probe_deflection"], "t": out["t"]}
    basis = None
    if config["family"].startswith("fncf-variable"):
        rule = config["family"].split("-")[-1]
        basis = VariableBasis(config["modes"], threshold_rel=config["threshold"], reactivation=rule)
    result = fs.SolveDynamic(make(), fs.time_step_settings(dt, t_end), basis=basis)
    a = result.arrays()
    return {"wall_s": result.info["wall_time_s"], "deflection": a["sensor_values"][:, 0], "t": a["t"],
            "mean_active": float(a["n_active"].mean())}


def configurations(scenario, quick, t_end, histories):
    dts = [2e-4, 1e-4] if quick else [4e-4, 2e-4, 1e-4]
    modes = [5, 50] if quick else [5, 10, 20, 50]
    thresholds = [1e-2, 1e-4] if quick else [10.0 ** -k for k in range(2, 9)]
    out = []
    for dt in dts:
        base = {"scenario": scenario, "dt": dt, "t_end": t_end, "history": histories.get(dt)}
        out += [{**base, "family": "fncf-fixed", "modes": m, "threshold": None} for m in modes]
        for rule in ("seed", "predictive"):
            out += [{**base, "family": f"fncf-variable-{rule}", "modes": 50, "threshold": thr} for thr in thresholds]
        out += [{**base, "family": "exudyn-ffrf", "modes": m, "threshold": None} for m in (modes[:1] if quick else modes)]
    return out


def sweep(configs, repeats, executor):
    """Median wall time per configuration; submissions interleaved repeat by repeat."""
    futures = [(i, executor.submit(run_config, c)) for _ in range(repeats) for i, c in enumerate(configs)]
    runs = {}
    for i, future in futures:
        runs.setdefault(i, []).append(future.result())
    return [{"wall_s": statistics.median(r["wall_s"] for r in runs[i]), "wall_all": [r["wall_s"] for r in runs[i]],
             "deflection": runs[i][0]["deflection"], "t": runs[i][0]["t"], "mean_active": runs[i][0].get("mean_active")}
            for i in range(len(configs))]


def main(argv=None):
    from fncf_exu.app.run import relative_rms
    from fncf_exu.app.tooling import add_output_options, output_dir
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="rotor-cyclic", choices=["rotor-cyclic", "rotor-drum"])
    p.add_argument("--quick", action="store_true", help="a short, small sweep (a check that this works)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--scheduler", default=None, help="dask.distributed scheduler address")
    p.add_argument("--t-end", type=float, default=None)
    add_output_options(p, "bench_work_precision")
    args = p.parse_args(argv)
    out = output_dir(args, "bench_work_precision", quick=args.quick or args.t_end is not None)
    t_end = args.t_end or (0.05 if args.quick else 1.0)
    repeats = args.repeats if not args.quick else max(1, min(args.repeats, 3))
    tmp = Path(tempfile.mkdtemp(prefix="work-precision-"))
    histories = {}
    if args.scenario == "rotor-drum":
        from fncf_exu.rotor.drum import DrumDEM, DrumSettings
        from fncf_exu.coupling.dem_loads import contact_history
        from fncf_exu.rotor.mesher import rotor_mesh
        contact_history(DrumDEM(DrumSettings(), contacts="rotor"), rotor_mesh(), 1e-4, t_end).save(tmp / "h.npz")
        for dt in (REF_DT, 1e-4, 2e-4, 4e-4):
            histories[dt] = str(resample(tmp / "h.npz", dt, tmp / f"h-{dt:g}.npz"))
    configs = configurations(args.scenario, args.quick, t_end, histories)
    reference_config = {"scenario": args.scenario, "dt": REF_DT if not args.quick else 2.5e-5, "t_end": t_end,
                        "family": "fncf-fixed", "modes": 50, "threshold": None,
                        "history": histories.get(REF_DT)}
    if args.scheduler:
        from distributed import Client
        client = Client(args.scheduler)
        executor = client.get_executor()
    else:
        executor = ProcessPoolExecutor(max_workers=args.workers)
    with executor:
        reference = executor.submit(run_config, reference_config).result()
        results = sweep(configs, repeats, executor)
    ref_t, ref_d = reference["t"], reference["deflection"]
    fixed_same_dt = {c["dt"]: r for c, r in zip(configs, results) if c["family"] == "fncf-fixed" and c["modes"] == 50}
    rows = []
    for c, r in zip(configs, results):
        stride = int(round(c["dt"] / reference_config["dt"]))
        rows.append({"family": c["family"], "modes": c["modes"], "threshold_rel": c["threshold"], "dt": c["dt"],
                     "wall_s": r["wall_s"], "error_vs_reference": relative_rms(r["deflection"], ref_d[stride - 1::stride]),
                     "error_vs_fixed50_same_dt": relative_rms(r["deflection"], fixed_same_dt[c["dt"]]["deflection"]),
                     "mean_active": r["mean_active"]})
    stem = f"work_precision_{args.scenario}"
    with open(out / f"{stem}.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    text = _markdown(rows, args, t_end, reference_config["dt"], repeats)
    (out / f"{stem}.md").write_text(text)
    _plot(rows, out / f"{stem}.png", args.scenario, t_end)
    print(text)
    return rows


def _pareto(rows, key, limit):
    best = {}
    for r in rows:
        if r[key] <= limit and (r["family"] not in best or r["wall_s"] < best[r["family"]]["wall_s"]):
            best[r["family"]] = r
    return best


def _markdown(rows, args, t_end, ref_dt, repeats):
    lines = [f"{args.scenario}, t_end = {t_end:g} s, reference FNCF fixed 50 modes at dt = {ref_dt:g}; "
             f"wall = median stepping time of {repeats} interleaved repeats.", ""]
    for key, label in (("error_vs_reference", "against the dt-converged reference"),
                       ("error_vs_fixed50_same_dt", "against the fixed 50-mode basis at the same dt")):
        best = _pareto(rows, key, 0.01)
        if not best:
            lines.append(f"- **1 % {label}:** no configuration reaches it.")
            continue
        parts = [f"{fam} {r['wall_s']:.3f} s (m={r['modes']}, thr={r['threshold_rel']}, dt={r['dt']:g})"
                 for fam, r in sorted(best.items(), key=lambda kv: kv[1]["wall_s"])]
        lines.append(f"- **fastest at ≤ 1 % {label}:** " + "; ".join(parts))
        if "fncf-variable-predictive" in best and "exudyn-ffrf" in best:
            ratio = best["exudyn-ffrf"]["wall_s"] / best["fncf-variable-predictive"]["wall_s"]
            lines.append(f"  → the variable basis is {ratio:.1f}× faster than the fastest Exudyn FFRF at that error.")
    lines += ["", "| family | m | threshold | dt | wall [s] | error vs reference | error vs fixed-50 same dt | mean active |",
              "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['family']} | {r['modes']} | {r['threshold_rel'] if r['threshold_rel'] else '—'} | "
                     f"{r['dt']:g} | {r['wall_s']:.3f} | {r['error_vs_reference']:.2e} | "
                     f"{r['error_vs_fixed50_same_dt']:.2e} | {r['mean_active'] if r['mean_active'] else '—'} |")
    return "\n".join(lines) + "\n"


def _plot(rows, path, scenario, t_end):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=False)
    for ax, key, title in ((axes[0], "error_vs_reference", "error vs dt-converged reference"),
                           (axes[1], "error_vs_fixed50_same_dt", "error vs fixed 50 modes, same dt")):
        for k, family in enumerate(dict.fromkeys(r["family"] for r in rows)):
            sel = sorted((r for r in rows if r["family"] == family and r[key] > 0), key=lambda r: r["wall_s"])
            color = f"C{k}"
            ax.loglog([r["wall_s"] for r in sel], [r[key] for r in sel], "o", color=color, alpha=0.45, ms=4)
            front, best = [], np.inf        # the family's Pareto front: its line
            for r in sel:
                if r[key] < best:
                    best = r[key]
                    front.append((r["wall_s"], best))
            if front:
                ax.loglog(*zip(*front), "-", color=color, label=family)
        ax.axhline(0.01, color="r", ls="--", lw=0.8)
        ax.set_xlabel(f"stepping wall time for {t_end:g} s [s]")
        ax.set_ylabel("relative RMS probe error")
        ax.set_title(title + " (points: all runs, lines: Pareto front)", fontsize=9)
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"work-precision, {scenario}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


if __name__ == "__main__":
    from fncf_exu.app.tooling import run_tool
    sys.exit(run_tool(main, "bench_work_precision.py"))
