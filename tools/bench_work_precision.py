"""Work-precision: stepping wall time against probe error, for every method family, on one case.

    python tools/bench_work_precision.py [--scenario rotor-cyclic|rotor-drum] [--quick] [--undamped]
                                         [--damping-ratio Z] [--initial-state static|rest]
                                         [--repeats 3] [--workers 2] [--scheduler ADDRESS]
                                         [--out DIR | --update-committed]

The cases are damped (ζ = 0.02, the rotor default) and statically started (SolveStatic) unless
``--undamped`` (ζ = 0 and a start at rest: the runs before damping, kept reproducible) or the explicit options
say otherwise. Reference for rotor-cyclic: the dt-converged solution of tools/reference.py (Richardson
extrapolation, cached; its own error estimate is printed); for rotor-drum, FNCF fixed 50 modes at
dt = 1.25e-5 on the same (replayed) loads. Configurations: FNCF fixed m ∈ {5, 10, 20, 50}; FNCF variable
basis, seed and default (predictive) rules, threshold_rel 1e-2 … 1e-8; Exudyn ``ObjectFFRFreducedOrder``
m ∈ {5, 10, 20, 50} with the same modal damping and the same static start; each at
dt ∈ {4e-4, 2e-4, 1e-4, 5e-5}. Each configuration runs ``--repeats`` times, interleaved (repeat-major
submission), and its median stepping wall time is kept. rotor-drum replays one recorded contact history
(piecewise constant per DEM step, averaged over coarser steps), so every configuration sees the same loads.

Runs go through a standard executor: local processes by default, or a dask.distributed cluster
(``--scheduler ADDRESS``) for sweeps that outgrow one machine. Timings from parallel workers share
the machine, so compare them as ratios within one sweep.
Writes ``work_precision_<scenario>[_undamped].csv``, ``.md`` and ``.png`` in ``--out`` (default
out/bench_work_precision); ``--update-committed`` replaces the committed ones in benchmarks/.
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


def case(scenario, history_path, model, form="compact", damping_ratio=0.0):
    """(make_system(model), loads for Exudyn, drive) of a scenario."""
    from fncf_exu.rotor.cases import rotor_cyclic_system, rotor_drum_system
    if scenario == "rotor-cyclic":
        make = lambda: rotor_cyclic_system(model, form, damping_ratio=damping_ratio)
        mbs = make()
        return make, mbs.load_list, mbs.drive_function
    from fncf_exu.coupling.dem_loads import ContactHistory, replay_loads
    history = ContactHistory.load(history_path)
    make = lambda: rotor_drum_system(model, history, form, damping_ratio=damping_ratio)
    mbs = make()
    return make, replay_loads(history), mbs.drive_function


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
    make, loads, drive = case(config["scenario"], config.get("history"), model,
                              damping_ratio=config.get("damping_ratio", 0.0))
    dt, t_end = config["dt"], config["t_end"]
    settings = fs.time_step_settings(dt, t_end)
    mbs = make()
    if config.get("initial_state", "rest") == "static":
        fs.SolveStatic(mbs, settings)
    if config["family"] == "exudyn-ffrf":
        from fncf_exu.bridges.exudyn import run_exudyn_ffrf
        obj = mbs.objects[0]
        out = run_exudyn_ffrf(model, drive, loads, PROBE_NODE, dt, t_end, damping=obj.modal_damping(),
                              initial_modal_coordinates=obj.initialModalCoordinates,
                              initial_modal_velocities=obj.initialModalVelocities)
        return {"wall_s": out["wall_time_s"], "deflection": out["probe_deflection"], "t": out["t"]}
    basis = None
    if config["family"].startswith("fncf-variable"):
        rule = config["family"].split("-")[-1]
        basis = VariableBasis(config["modes"], threshold_rel=config["threshold"], reactivation=rule)
    result = fs.SolveDynamic(mbs, settings, basis=basis)
    a = result.arrays()
    return {"wall_s": result.info["wall_time_s"], "deflection": a["sensor_values"][:, 0], "t": a["t"],
            "mean_active": float(a["n_active"].mean())}


def configurations(scenario, quick, t_end, histories, damping_ratio=0.0, initial_state="rest"):
    dts = [2e-4, 1e-4] if quick else [4e-4, 2e-4, 1e-4, 5e-5]
    modes = [5, 50] if quick else [5, 10, 20, 50]
    thresholds = [1e-2, 1e-4] if quick else [10.0 ** -k for k in range(2, 9)]
    out = []
    for dt in dts:
        base = {"scenario": scenario, "dt": dt, "t_end": t_end, "history": histories.get(dt),
                "damping_ratio": damping_ratio, "initial_state": initial_state}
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
    from fncf_exu.rotor.cases import DEFAULT_DAMPING_RATIO
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="rotor-cyclic", choices=["rotor-cyclic", "rotor-drum"])
    p.add_argument("--quick", action="store_true", help="a short, small sweep (a check that this works)")
    p.add_argument("--undamped", action="store_true", help="ζ = 0 and a start at rest (the runs before damping)")
    p.add_argument("--damping-ratio", type=float, default=None, help=f"default {DEFAULT_DAMPING_RATIO}")
    p.add_argument("--initial-state", default=None, choices=["static", "rest"], help="default static")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--scheduler", default=None, help="dask.distributed scheduler address")
    p.add_argument("--t-end", type=float, default=None)
    p.add_argument("--reference-dir", default="out/reference")
    add_output_options(p, "bench_work_precision")
    args = p.parse_args(argv)
    out = output_dir(args, "bench_work_precision", quick=args.quick or args.t_end is not None)
    zeta = args.damping_ratio if args.damping_ratio is not None else (0.0 if args.undamped else DEFAULT_DAMPING_RATIO)
    start = args.initial_state or ("rest" if args.undamped else "static")
    t_end = args.t_end or (0.05 if args.quick else 1.0)
    repeats = args.repeats if not args.quick else max(1, min(args.repeats, 3))
    tmp = Path(tempfile.mkdtemp(prefix="work-precision-"))
    histories = {}
    if args.scenario == "rotor-drum":
        from fncf_exu.rotor.drum import DrumDEM, DrumSettings
        from fncf_exu.coupling.dem_loads import contact_history
        from fncf_exu.rotor.mesher import rotor_mesh
        contact_history(DrumDEM(DrumSettings(), contacts="rotor"), rotor_mesh(), 1e-4, t_end).save(tmp / "h.npz")
        for dt in (REF_DT, 5e-5, 1e-4, 2e-4, 4e-4):
            histories[dt] = str(resample(tmp / "h.npz", dt, tmp / f"h-{dt:g}.npz"))
    configs = configurations(args.scenario, args.quick, t_end, histories, zeta, start)
    if args.scheduler:
        from distributed import Client
        client = Client(args.scheduler)
        executor = client.get_executor()
    else:
        executor = ProcessPoolExecutor(max_workers=args.workers)
    reference_note = ""
    with executor:
        if args.scenario == "rotor-cyclic":
            import importlib.util
            spec = importlib.util.spec_from_file_location("reference_tool", Path(__file__).with_name("reference.py"))
            ref_tool = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(ref_tool)
            options = ref_tool._options(scenario="rotor-cyclic", modes=50, t_end=t_end, damping_ratio=zeta,
                                        initial_state=start)
            levels = (2, 4) if args.quick else (4, 8, 16)
            ref = ref_tool.converged_reference(options, 1e-4, levels, args.reference_dir)
            reference = {"t": ref["t"], "deflection": ref["probe_deflection"]}
            est = float(ref["error_estimate"])
            reference_note = (f"the dt-converged solution (tools/reference.py: Richardson from dt = 1e-4/{levels[-2]} "
                              f"and 1e-4/{levels[-1]}, FNCF fixed 50 modes; its own error estimate "
                              f"{'n/a' if not np.isfinite(est) else f'{est:.1e}'})")
            error_of = lambda r: ref_tool.error_against(ref, r["t"], r["deflection"])
        else:
            reference_config = {"scenario": args.scenario, "dt": REF_DT if not args.quick else 2.5e-5, "t_end": t_end,
                                "family": "fncf-fixed", "modes": 50, "threshold": None, "damping_ratio": zeta,
                                "initial_state": start, "history": histories.get(REF_DT)}
            reference = executor.submit(run_config, reference_config).result()
            reference_note = f"FNCF fixed 50 modes at dt = {reference_config['dt']:g} on the same replayed loads"
            ref_t, ref_d = reference["t"], reference["deflection"]
            error_of = lambda r: relative_rms(r["deflection"], ref_d[int(round(r["t"][0] / ref_t[0])) - 1::
                                                                      int(round(r["t"][0] / ref_t[0]))])
        results = sweep(configs, repeats, executor)
    fixed_same_dt = {c["dt"]: r for c, r in zip(configs, results) if c["family"] == "fncf-fixed" and c["modes"] == 50}
    rows = []
    for c, r in zip(configs, results):
        rows.append({"family": c["family"], "modes": c["modes"], "threshold_rel": c["threshold"], "dt": c["dt"],
                     "wall_s": r["wall_s"], "error_vs_reference": error_of(r),
                     "error_vs_fixed50_same_dt": relative_rms(r["deflection"], fixed_same_dt[c["dt"]]["deflection"]),
                     "mean_active": r["mean_active"]})
    stem = f"work_precision_{args.scenario}" + ("_undamped" if zeta == 0.0 and start == "rest" else "")
    with open(out / f"{stem}.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    text = _markdown(rows, args, t_end, reference_note, repeats, zeta, start)
    (out / f"{stem}.md").write_text(text)
    _plot(rows, out / f"{stem}.png", args.scenario + f" (ζ = {zeta:g}, {start} start)", t_end)
    print(text)
    return rows


def dt_needed(rows, limit):
    """{(family, m or threshold): the largest swept dt whose error vs the reference is ≤ limit (None: none)}."""
    out = {}
    for r in rows:
        key = (r["family"], r["modes"] if r["threshold_rel"] is None else r["threshold_rel"])
        out.setdefault(key, None)
        if r["error_vs_reference"] <= limit and (out[key] is None or r["dt"] > out[key]):
            out[key] = r["dt"]
    return out


def _pareto(rows, key, limit):
    best = {}
    for r in rows:
        if r[key] <= limit and (r["family"] not in best or r["wall_s"] < best[r["family"]]["wall_s"]):
            best[r["family"]] = r
    return best


def _markdown(rows, args, t_end, reference_note, repeats, zeta, start):
    lines = [f"{args.scenario}, ζ = {zeta:g}, {start} start, t_end = {t_end:g} s; reference: {reference_note}; "
             f"wall = median stepping time of {repeats} interleaved repeats.", ""]
    for key, label in (("error_vs_reference", "against the reference"),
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
    need1, need01 = dt_needed(rows, 0.01), dt_needed(rows, 0.001)
    lines += ["", "**dt needed** (largest swept dt whose error against the reference is ≤ 1 % / ≤ 0.1 %; — none):", "",
              "| family | m / threshold | dt for 1 % | dt for 0.1 % |", "|---|---|---|---|"]
    fmt = lambda x: "—" if x is None else f"{x:g}"
    for k in need1:
        lines.append(f"| {k[0]} | {k[1]:g} | {fmt(need1[k])} | {fmt(need01[k])} |")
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
