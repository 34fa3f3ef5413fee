"""Variable versus fixed modal basis: run time against error, on the damped, statically started rotor cases.

    python tools/bench_variable_basis.py [--quick] [--repeats 5] [--dt 1e-4] [--t-end T] [--damping-ratio 0.02]
                                         [--initial-state static|rest] [--drum-t-end 0.5] [--spheres 72 8]
                                         [--no-sweep] [--out DIR | --update-committed]

1. rotor-cyclic (ζ = 0.02 and a static start by default): the default variable basis, the fixed 50 modes, a
   fixed basis of m′ modes (m′ the variable basis' mean active count) and the best fixed basis (the fewest
   lowest modes that reach the variable basis' error against the converged reference of tools/reference.py)
   run alternately in this one process, ``--repeats`` times; medians of the stepping wall times and of the
   per-repeat ratios. Errors: relative RMS probe deflection against the converged reference (its own error
   estimate printed) and, beside it, against the fixed 50 modes at the same dt.
2. Sweep: relative thresholds 1e-2 … 1e-8 for each rule and energy measure (``--no-sweep`` skips it).
3. rotor-drum, one-way: a recorded DEM contact history (``--spheres`` sphere counts; a sparsely filled drum
   is where SPEC §12 expects the variable basis to win) replayed, damped: variable against fixed 50 and the
   best fixed basis, errors against the fixed 50 modes at the same dt (the loads exist only at the DEM step).

Writes ``variable_basis.json``, ``variable_basis.csv`` (the sweep), ``variable_basis.md`` and
``variable_basis.png`` in ``--out`` (default out/bench_variable_basis); ``--update-committed`` replaces the
committed ones in benchmarks/.
"""
import argparse
import csv
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import fncf_exu.system as fs                                           # noqa: E402
from fncf_exu.solvers.basis import VariableBasis                        # noqa: E402
from fncf_exu.rotor.cases import rotor_cyclic_system, rotor_drum_system  # noqa: E402
from fncf_exu.rotor.model import rotor_modal_model                      # noqa: E402
from fncf_exu.app.run import DEFAULT_THRESHOLD_REL, relative_rms        # noqa: E402
from fncf_exu.app.tooling import add_output_options, output_dir, run_tool  # noqa: E402

CONFIGS = [("seed", "modal"), ("predictive", "modal"), ("predictive", "seed")]
FIXED_SCAN = tuple(range(2, 21)) + (25, 30, 40)


class Case:
    """One scene, run with any basis: ``make(model)`` builds the system, statically started if asked."""

    def __init__(self, make, dt, t_end, static):
        self.make, self.dt, self.t_end, self.static = make, dt, t_end, static
        self.models = {}

    def model(self, m):
        if m not in self.models:
            self.models[m] = rotor_modal_model(50).truncated(m) if m < 50 else rotor_modal_model(50)
        return self.models[m]

    def run(self, m=50, basis=None):
        mbs = self.make(self.model(m))
        settings = fs.time_step_settings(self.dt, self.t_end)
        if self.static:
            fs.SolveStatic(mbs, settings)
        result = fs.SolveDynamic(mbs, settings, basis=basis)
        a = result.arrays()
        return {"probe": a["sensor_values"][:, 0], "t": a["t"], "wall_s": result.info["wall_time_s"],
                "mean_active": float(a["n_active"].mean()), "info": result.info}


def default_basis(m=50, **kw):
    return VariableBasis(m, threshold_rel=kw.pop("threshold_rel", DEFAULT_THRESHOLD_REL), **kw)


def best_fixed(case, error_of, target, cache):
    """The fewest lowest modes whose error (``error_of(run)``) is ≤ target, scanning FIXED_SCAN; None if none."""
    for m in FIXED_SCAN:
        if m not in cache:
            cache[m] = error_of(case.run(m))
        if cache[m] <= target:
            return m
    return None


def alternate(case, runs, repeats, log):
    """runs: {name: (m, basis factory or None)}, run round-robin ``repeats`` times; medians and the
    per-repeat ratios of every run's wall time to the variable basis'."""
    walls = {k: [] for k in runs}
    for rep in range(repeats):
        for name, (m, factory) in runs.items():
            walls[name].append(case.run(m, factory() if factory else None)["wall_s"])
        log(f"  repeat {rep + 1}/{repeats}: " + ", ".join(f"{k} {v[-1]:.3f} s" for k, v in walls.items()))
    ratios = {k: [w / v for w, v in zip(walls[k], walls["variable"])] for k in runs if k != "variable"}
    return ({k: statistics.median(v) for k, v in walls.items()}, {k: statistics.median(v) for k, v in ratios.items()},
            walls)


def cyclic_part(args, log):
    import reference as ref_tool
    t_end = args.t_end or (0.1 if args.quick else 1.0)
    options = ref_tool._options(scenario="rotor-cyclic", modes=50, t_end=t_end, damping_ratio=args.damping_ratio,
                                initial_state=args.initial_state)
    zeta, _ = options.damping()
    levels = (2, 4) if args.quick else (4, 8, 16)
    reference = ref_tool.converged_reference(options, args.dt, levels, args.reference_dir, log=log)
    est = float(reference["error_estimate"])
    case = Case(lambda model: rotor_cyclic_system(model, "compact", damping_ratio=zeta), args.dt, t_end,
                args.initial_state == "static")
    case.run(50, default_basis())                           # compile / load the kernels first
    vs_ref = lambda run: ref_tool.error_against(reference, run["t"], run["probe"])
    fixed50 = case.run(50)
    variable = case.run(50, default_basis())
    err_var = vs_ref(variable)
    errors = {}
    m_best = best_fixed(case, vs_ref, err_var, errors)
    m_mean = max(1, int(round(variable["mean_active"])))
    errors.setdefault(m_mean, vs_ref(case.run(m_mean)))
    coarse = {}
    for thr in args.cyclic_thresholds:        # a coarser threshold that still keeps 1 %: the fair speed
        if thr != DEFAULT_THRESHOLD_REL:
            r = case.run(50, default_basis(threshold_rel=thr))
            coarse[thr] = {"error_vs_reference": vs_ref(r), "mean_active": r["mean_active"]}
    runs = {"variable": (50, default_basis), "fixed 50": (50, None), f"fixed {m_mean} (m′)": (m_mean, None)}
    if m_best is not None and m_best != m_mean:
        runs[f"fixed {m_best} (best)"] = (m_best, None)
    for thr in coarse:
        runs[f"variable {thr:g}"] = (50, lambda thr=thr: default_basis(threshold_rel=thr))
    m_1pc = best_fixed(case, vs_ref, 0.01, errors)
    if m_1pc is not None and f"fixed {m_1pc} (m′)" not in runs and f"fixed {m_1pc} (best)" not in runs:
        runs[f"fixed {m_1pc} (1 %)"] = (m_1pc, None)
    log(f"rotor-cyclic, ζ={zeta}, {args.initial_state} start: variable {variable['mean_active']:.2f} modes, error "
        f"{err_var:.3e} vs reference; best fixed {m_best}")
    medians, ratios, walls = alternate(case, runs, args.repeats, log)
    best_key = f"fixed {m_best} (best)" if m_best is not None and m_best != m_mean else f"fixed {m_mean} (m′)"
    out = {"scenario": "rotor-cyclic", "dt": args.dt, "t_end": t_end, "damping_ratio": zeta,
           "initial_state": args.initial_state, "reference": reference["path"], "reference_error_estimate": est,
           "reference_levels": list(levels), "variable_error_vs_reference": err_var,
           "variable_error_vs_fixed50": relative_rms(variable["probe"], fixed50["probe"]),
           "fixed50_error_vs_reference": vs_ref(fixed50), "mean_active": variable["mean_active"],
           "reactivations": variable["info"]["reactivations"], "deactivations": variable["info"]["deactivations"],
           "set_changes": variable["info"].get("set_changes"),
           "set_inverse_updates": variable["info"].get("set_inverse_updates"),
           "set_inverse_fresh": variable["info"].get("set_inverse_fresh"),
           "fixed_errors_vs_reference": {int(k): v for k, v in sorted(errors.items())}, "best_fixed": m_best,
           "m_mean": m_mean, "wall_median_s": medians, "ratio_to_variable_median": ratios, "walls": walls,
           "best_fixed_key": best_key, "coarser_thresholds": {f"{k:g}": v for k, v in coarse.items()},
           "fewest_fixed_at_1pc": m_1pc}
    return out, case, reference, fixed50


def sweep_part(args, case, reference, fixed50, log):
    import reference as ref_tool
    thresholds = [1e-2, 1e-4, 1e-6] if args.quick else [10.0 ** -k for k in range(2, 9)]
    rows = []
    for rule, energy in CONFIGS:
        for thr in thresholds:
            r = case.run(50, VariableBasis(50, threshold_rel=thr, reactivation=rule, energy=energy))
            rows.append({"rule": rule, "energy": energy, "threshold_rel": thr,
                         "error_vs_reference": ref_tool.error_against(reference, r["t"], r["probe"]),
                         "error_vs_fixed50": relative_rms(r["probe"], fixed50["probe"]),
                         "mean_active": r["mean_active"], "wall_s": r["wall_s"],
                         "speedup_vs_fixed50": fixed50["wall_s"] / r["wall_s"],
                         "reactivations": r["info"]["reactivations"], "deactivations": r["info"]["deactivations"],
                         "discarded_energy": r["info"]["discarded_energy"], "discard_bound": r["info"]["discard_bound"]})
            log(f"  {rule:10s} {energy:5s} {thr:.0e}: error {rows[-1]['error_vs_reference']:.2e}, "
                f"{rows[-1]['mean_active']:.1f} modes, {r['wall_s']:.3f} s")
    return rows


def drum_history(n_spheres, t_end, dt, cache_dir, log):
    """A one-way DEM contact history (cached on disk: the DEM is the slow part)."""
    from fncf_exu.coupling.dem_loads import ContactHistory, contact_history
    from fncf_exu.rotor.drum import DrumDEM, DrumSettings
    from fncf_exu.rotor.mesher import rotor_mesh
    path = Path(cache_dir) / f"drum_history_{n_spheres}_{t_end:g}_{dt:g}.npz"
    if not path.exists():
        start = time.perf_counter()
        h = contact_history(DrumDEM(DrumSettings(n_spheres=n_spheres), contacts="rotor"), rotor_mesh(), dt, t_end)
        path.parent.mkdir(parents=True, exist_ok=True)
        h.save(path)
        log(f"  DEM {n_spheres} spheres, {t_end:g} s: {time.perf_counter() - start:.1f} s")
    return ContactHistory.load(path)


def drum_part(args, n_spheres, log):
    t_end = 0.1 if args.quick else args.drum_t_end
    history = drum_history(n_spheres, t_end, args.dt, args.reference_dir, log)
    zeta = 0.02 if args.damping_ratio is None else args.damping_ratio
    case = Case(lambda model: rotor_drum_system(model, history, "compact", damping_ratio=zeta), args.dt, t_end,
                args.initial_state == "static")
    fixed50 = case.run(50)
    variable = case.run(50, default_basis())
    vs50 = lambda run: relative_rms(run["probe"], fixed50["probe"])
    err_var = vs50(variable)
    errors = {}
    m_best = best_fixed(case, vs50, err_var, errors)
    m_mean = max(1, int(round(variable["mean_active"])))
    errors.setdefault(m_mean, vs50(case.run(m_mean)))
    coarse = {}
    for thr in args.drum_thresholds:          # a coarser threshold that still keeps 1 %: the fair speed
        if thr != DEFAULT_THRESHOLD_REL:
            r = case.run(50, default_basis(threshold_rel=thr))
            coarse[thr] = {"error_vs_fixed50": vs50(r), "mean_active": r["mean_active"]}
    runs = {"variable": (50, default_basis), "fixed 50": (50, None), f"fixed {m_mean} (m′)": (m_mean, None)}
    if m_best is not None and m_best != m_mean:
        runs[f"fixed {m_best} (best)"] = (m_best, None)
    for thr in coarse:
        runs[f"variable {thr:g}"] = (50, lambda thr=thr: default_basis(threshold_rel=thr))
    m_1pc = best_fixed(case, vs50, 0.01, errors)
    if m_1pc is not None and m_1pc not in (m_mean, m_best):
        runs[f"fixed {m_1pc} (1 %)"] = (m_1pc, None)
    log(f"rotor-drum {n_spheres} spheres: variable {variable['mean_active']:.2f} modes, error {err_var:.3e} vs "
        f"fixed 50; best fixed {m_best}; contacts in {100 * float(np.mean(history.n_contacts > 0)):.0f} % of steps")
    medians, ratios, walls = alternate(case, runs, args.repeats, log)
    best_key = f"fixed {m_best} (best)" if m_best is not None and m_best != m_mean else f"fixed {m_mean} (m′)"
    return {"scenario": f"rotor-drum ({n_spheres} spheres, one-way replay)", "n_spheres": n_spheres, "dt": args.dt,
            "t_end": t_end, "damping_ratio": zeta, "contact_fraction": float(np.mean(history.n_contacts > 0)),
            "variable_error_vs_fixed50": err_var, "mean_active": variable["mean_active"],
            "reactivations": variable["info"]["reactivations"], "set_changes": variable["info"].get("set_changes"),
            "fixed_errors_vs_fixed50": {int(k): v for k, v in sorted(errors.items())}, "best_fixed": m_best,
            "m_mean": m_mean, "wall_median_s": medians, "ratio_to_variable_median": ratios, "walls": walls,
            "best_fixed_key": best_key, "coarser_thresholds": {f"{k:g}": v for k, v in coarse.items()},
            "fewest_fixed_at_1pc": m_1pc}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="0.1 s runs, three thresholds: a check that this works (CI)")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--dt", type=float, default=1e-4)
    p.add_argument("--t-end", type=float, default=None)
    p.add_argument("--damping-ratio", type=float, default=None, help="default: the rotor cases' ζ = 0.02")
    p.add_argument("--initial-state", default="static", choices=["static", "rest"])
    p.add_argument("--drum-t-end", type=float, default=0.5)
    p.add_argument("--spheres", type=int, nargs="*", default=None,
                   help="rotor-drum sphere counts (default 72 and 8; --quick: 72; none: skip)")
    p.add_argument("--cyclic-thresholds", type=float, nargs="*", default=[DEFAULT_THRESHOLD_REL, 7e-3],
                   help="rotor-cyclic: variable-basis thresholds timed beside the default (7e-3: the coarsest of "
                        "1e-3…1e-2 that keeps 1 %% against the reference, 0.91 %% when measured)")
    p.add_argument("--drum-thresholds", type=float, nargs="*", default=[DEFAULT_THRESHOLD_REL, 1e-2, 1e-1])
    p.add_argument("--no-sweep", action="store_true")
    p.add_argument("--no-cyclic", action="store_true", help="only the rotor-drum part (no cyclic, no sweep)")
    p.add_argument("--reference-dir", default="out/reference")
    add_output_options(p, "bench_variable_basis")
    args = p.parse_args(argv)
    out = output_dir(args, "bench_variable_basis", quick=args.quick or args.t_end is not None)
    if args.spheres is None:
        args.spheres = [72] if args.quick else [72, 8]
    args.repeats = max(3, args.repeats) if not args.quick else max(1, min(args.repeats, 3))
    log = lambda s: print(s, file=sys.stderr, flush=True)
    if args.no_cyclic:
        drums = [drum_part(args, n, log) for n in args.spheres]
        (out / "variable_basis_drum.json").write_text(json.dumps(drums, indent=1))
        text = "\n".join(_drum_lines(d) for d in drums)
        (out / "variable_basis_drum.md").write_text(text)
        print(text)
        return {"drum": drums}
    cyclic, case, reference, fixed50 = cyclic_part(args, log)
    rows = [] if args.no_sweep else sweep_part(args, case, reference, fixed50, log)
    drums = [drum_part(args, n, log) for n in args.spheres]
    data = {"cyclic": cyclic, "drum": drums, "sweep": rows}
    (out / "variable_basis.json").write_text(json.dumps(data, indent=1))
    if rows:
        with open(out / "variable_basis.csv", "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        _plot(rows, cyclic, out / "variable_basis.png")
    text = _markdown(data, args)
    (out / "variable_basis.md").write_text(text)
    print(text)
    return data


def _speed_lines(d, label_err):
    med, ratio = d["wall_median_s"], d["ratio_to_variable_median"]
    m_key = f"fixed {d['m_mean']} (m′)"
    lines = [f"- variable basis: {d['mean_active']:.2f} modes on average, {d.get('set_changes')} set changes; error "
             f"{d[label_err]:.3e}.",
             "- stepping wall time (median): " + ", ".join(f"{k} {v:.3f} s" for k, v in med.items()) + ".",
             f"- **variable vs fixed 50: {ratio['fixed 50']:.2f}× faster**; per-step cost of the variable basis vs a "
             f"fixed basis of m′ = {d['m_mean']} modes: **{1 / ratio[m_key]:.2f}×**."]
    best = d["best_fixed"]
    if best is None:
        lines.append("- no fixed truncated basis up to 40 modes reaches the variable basis' error.")
    else:
        r = ratio[d["best_fixed_key"]]
        verdict = "faster" if r >= 1 else "slower"
        lines.append(f"- **best fixed basis reaching the same error: {best} lowest modes**; the variable basis is "
                     f"{r if r >= 1 else 1 / r:.2f}× {verdict} than it.")
    return lines


def _coarser_lines(d, err_key, against):
    """The coarser thresholds' speed (median of the per-repeat ratios to fixed 50) and the fewest lowest modes
    within 1 %."""
    lines = []
    for thr, c in d.get("coarser_thresholds", {}).items():
        key = f"variable {float(thr):g}"
        walls = d["walls"]
        ratio = statistics.median(f / v for f, v in zip(walls["fixed 50"], walls[key]))
        lines.append(f"- variable at threshold_rel {thr}: {c['mean_active']:.2f} modes, error {c[err_key]:.3e}, "
                     f"{d['wall_median_s'][key]:.3f} s: **{ratio:.2f}× faster than fixed 50**.")
    if d.get("fewest_fixed_at_1pc") is not None:
        m = d["fewest_fixed_at_1pc"]
        errors = d.get("fixed_errors_vs_fixed50", d.get("fixed_errors_vs_reference"))
        key = next(k for k in d["wall_median_s"] if k.startswith(f"fixed {m} "))
        lines.append(f"- fewest lowest modes within 1 % of {against}: {m} ({errors[m]:.2e}), "
                     f"{d['wall_median_s'][key]:.3f} s.")
    return lines


def _drum_lines(d):
    lines = [f"**{d['scenario']}**, dt = {d['dt']:g} s, t_end = {d['t_end']:g} s, ζ = {d['damping_ratio']:g}, "
             f"rotor contacts in {100 * d['contact_fraction']:.0f} % of the steps; errors against the fixed 50 "
             f"modes at the same dt:"]
    lines += _speed_lines(d, "variable_error_vs_fixed50")
    lines += _coarser_lines(d, "error_vs_fixed50", "fixed 50")
    lines += ["", "fixed lowest-mode bases, error against fixed 50: " +
              ", ".join(f"{m}: {e:.2e}" for m, e in d["fixed_errors_vs_fixed50"].items()), ""]
    return "\n".join(lines)


def _markdown(data, args):
    c = data["cyclic"]
    lines = [f"rotor-cyclic, 50 modes, compact form, dt = {c['dt']:g} s, t_end = {c['t_end']:g} s, ζ = "
             f"{c['damping_ratio']:g}, {c['initial_state']} start, {args.repeats} alternating repeats in one process; "
             f"default variable basis: predictive rule, modal energy, threshold_rel = {DEFAULT_THRESHOLD_REL:g}.",
             f"Errors: relative RMS probe deflection against the converged reference (tools/reference.py, Richardson "
             f"levels {c['reference_levels']}, its own error estimate {c['reference_error_estimate']:.1e}); the "
             f"fixed 50 modes at this dt are {c['fixed50_error_vs_reference']:.3e} from it, the variable basis "
             f"{c['variable_error_vs_fixed50']:.3e} from the fixed 50 at the same dt.", ""]
    lines += _speed_lines(c, "variable_error_vs_reference")
    lines += _coarser_lines(c, "error_vs_reference", "the reference")
    lines += ["", "fixed lowest-mode bases, error against the reference: " +
              ", ".join(f"{m}: {e:.2e}" for m, e in c["fixed_errors_vs_reference"].items()), ""]
    lines += [_drum_lines(d) for d in data["drum"]]
    if data["sweep"]:
        lines += ["| rule | energy | threshold_rel | error vs reference | error vs fixed 50 | mean active | wall [s] | "
                  "speed-up vs fixed 50 | reactivations | discarded [J] | bound [J] |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in data["sweep"]:
            lines.append(f"| {r['rule']} | {r['energy']} | {r['threshold_rel']:.0e} | {r['error_vs_reference']:.2e} | "
                         f"{r['error_vs_fixed50']:.2e} | {r['mean_active']:.2f} | {r['wall_s']:.3f} | "
                         f"{r['speedup_vs_fixed50']:.2f} | {r['reactivations']} | {r['discarded_energy']:.2e} | "
                         f"{r['discard_bound']:.2e} |")
    return "\n".join(lines) + "\n"


def _plot(rows, cyclic, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4))
    for rule, energy in CONFIGS:
        sel = [r for r in rows if r["rule"] == rule and r["energy"] == energy]
        label = f"{rule} rule, {energy} energy"
        left.loglog([r["wall_s"] for r in sel], [max(r["error_vs_reference"], 1e-9) for r in sel], "o-", label=label)
        right.semilogy([r["mean_active"] for r in sel], [max(r["error_vs_reference"], 1e-9) for r in sel], "o-",
                       label=label)
    fixed = cyclic["fixed_errors_vs_reference"]
    right.semilogy(list(fixed), list(fixed.values()), "k.--", label="fixed lowest modes")
    left.axvline(cyclic["wall_median_s"]["fixed 50"], color="k", ls=":", label="fixed 50 modes")
    left.set_xlabel(f"stepping wall time for {cyclic['t_end']:g} s [s]")
    right.set_xlabel("(mean) active modes")
    for ax in (left, right):
        ax.set_ylabel("probe error vs converged reference")
        ax.axhline(0.01, color="r", lw=0.8, ls="--")
        ax.grid(alpha=0.3, which="both")
    left.legend(fontsize=7)
    right.legend(fontsize=7)
    fig.suptitle(f"variable modal basis, damped rotor-cyclic (ζ = {cyclic['damping_ratio']:g}, "
                 f"{cyclic['initial_state']} start)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(run_tool(main, "bench_variable_basis.py"))
