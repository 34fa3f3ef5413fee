"""Variable versus fixed modal basis on rotor-cyclic: run time against error, and the threshold sweep.

    python tools/bench_variable_basis.py [--quick] [--repeats 5] [--out DIR | --update-committed]

1. Speed: the fixed 50-mode basis and the default variable basis run alternately in this one
   process, ``--repeats`` times; the median ratio of their stepping wall times is reported (the
   machine is noisy, so only ratios within one run mean anything).
2. Sweep: relative thresholds 1e-2 … 1e-8 for each rule (seed, predictive) and energy measure;
   the probe-deflection error (relative RMS against the fixed basis in the same form and dt), the
   mean active mode count, the wall time and the reactivation count.

Writes ``variable_basis.csv``, ``variable_basis.md`` and ``variable_basis.png`` in ``--out`` (default
out/bench_variable_basis); ``--update-committed`` replaces the committed ones in benchmarks/.
"""
import argparse
import csv
import statistics
import sys
import time


import fncf_exu.system as fs
from fncf_exu.solvers.basis import VariableBasis
from fncf_exu.rotor.cases import rotor_cyclic_system
from fncf_exu.rotor.model import rotor_modal_model
from fncf_exu.app.run import DEFAULT_THRESHOLD_REL, relative_rms
from fncf_exu.app.tooling import add_output_options, output_dir, run_tool

CONFIGS = [("seed", "modal"), ("predictive", "modal"), ("predictive", "seed")]


def solve(model, dt, t_end, basis=None):
    result = fs.SolveDynamic(rotor_cyclic_system(model, "compact"), fs.time_step_settings(dt, t_end), basis=basis)
    return result.arrays(), result.info


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="0.1 s, three thresholds: a check that this works (CI)")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--modes", type=int, default=50)
    p.add_argument("--dt", type=float, default=1e-4)
    p.add_argument("--t-end", type=float, default=None)
    add_output_options(p, "bench_variable_basis")
    args = p.parse_args(argv)
    out = output_dir(args, "bench_variable_basis", quick=args.quick or args.t_end is not None)
    t_end = args.t_end or (0.1 if args.quick else 1.0)
    thresholds = [1e-2, 1e-4, 1e-6] if args.quick else [10.0 ** -k for k in range(2, 9)]
    repeats = max(3, args.repeats)
    model = rotor_modal_model(args.modes)
    solve(model, args.dt, min(t_end, 0.01))                  # compile / load the kernels first

    def default_basis():
        return VariableBasis(args.modes, threshold_rel=DEFAULT_THRESHOLD_REL)

    # 1. speed, alternating
    fixed_times, variable_times = [], []
    for r in range(repeats):
        fixed, info_fixed = solve(model, args.dt, t_end)
        variable, info_var = solve(model, args.dt, t_end, default_basis())
        fixed_times.append(info_fixed["wall_time_s"])
        variable_times.append(info_var["wall_time_s"])
        print(f"repeat {r + 1}/{repeats}: fixed {fixed_times[-1]:.3f} s, variable {variable_times[-1]:.3f} s",
              file=sys.stderr)
    ratios = [f / v for f, v in zip(fixed_times, variable_times)]
    speed = {"fixed_wall_s": statistics.median(fixed_times), "variable_wall_s": statistics.median(variable_times),
             "median_ratio": statistics.median(ratios), "ratios": ratios,
             "error": relative_rms(variable["sensor_values"][:, 0], fixed["sensor_values"][:, 0]),
             "mean_active": float(variable["n_active"].mean())}

    # 2. sweep
    rows = []
    for rule, energy in CONFIGS:
        for thr in thresholds:
            start = time.perf_counter()
            arrays, info = solve(model, args.dt, t_end, VariableBasis(args.modes, threshold_rel=thr,
                                                                      reactivation=rule, energy=energy))
            rows.append({"rule": rule, "energy": energy, "threshold_rel": thr,
                         "error": relative_rms(arrays["sensor_values"][:, 0], fixed["sensor_values"][:, 0]),
                         "mean_active": float(arrays["n_active"].mean()), "wall_s": info["wall_time_s"],
                         "speedup_vs_fixed": speed["fixed_wall_s"] / info["wall_time_s"],
                         "reactivations": info["reactivations"], "deactivations": info["deactivations"],
                         "discarded_energy": info["discarded_energy"], "discard_bound": info["discard_bound"],
                         "factorizations": info["factorizations"]})
            print(f"{rule:10s} {energy:5s} {thr:.0e}: error {rows[-1]['error']:.2e}, "
                  f"{rows[-1]['mean_active']:.1f} modes, {time.perf_counter() - start:.2f} s", file=sys.stderr)

    with open(out / "variable_basis.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    table = _markdown(speed, rows, repeats, t_end, args)
    (out / "variable_basis.md").write_text(table)
    _plot(rows, speed, out / "variable_basis.png", t_end)
    print(table)
    return speed, rows


def _markdown(speed, rows, repeats, t_end, args):
    lines = [f"rotor-cyclic, {args.modes} modes, compact form, dt = {args.dt:g} s, t_end = {t_end:g} s; "
             f"error = relative RMS probe deflection against the fixed {args.modes}-mode basis.", "",
             f"**Speed** (default: predictive, modal energy, threshold_rel = {DEFAULT_THRESHOLD_REL:g}; "
             f"{repeats} alternating repeats): fixed {speed['fixed_wall_s']:.3f} s, variable "
             f"{speed['variable_wall_s']:.3f} s, median ratio **{speed['median_ratio']:.2f}×** "
             f"(all: {', '.join(f'{r:.2f}' for r in speed['ratios'])}); error {speed['error']:.2%}, "
             f"{speed['mean_active']:.2f} modes active on average.", "",
             "| rule | energy | threshold_rel | error | mean active | wall [s] | speed-up | reactivations | "
             "discarded [J] | bound [J] |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['rule']} | {r['energy']} | {r['threshold_rel']:.0e} | {r['error']:.2e} | "
                     f"{r['mean_active']:.2f} | {r['wall_s']:.3f} | {r['speedup_vs_fixed']:.2f} | {r['reactivations']} "
                     f"| {r['discarded_energy']:.2e} | {r['discard_bound']:.2e} |")
    return "\n".join(lines) + "\n"


def _plot(rows, speed, path, t_end):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker  # noqa: F401
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4))
    for rule, energy in CONFIGS:
        sel = [r for r in rows if r["rule"] == rule and r["energy"] == energy]
        label = f"{rule} rule, {energy} energy"
        left.loglog([r["wall_s"] for r in sel], [max(r["error"], 1e-9) for r in sel], "o-", label=label)
        right.semilogy([r["mean_active"] for r in sel], [max(r["error"], 1e-9) for r in sel], "o-", label=label)
    left.axvline(speed["fixed_wall_s"], color="k", ls=":", label="fixed 50 modes")
    left.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    left.set_xlabel(f"stepping wall time for {t_end:g} s [s]")
    right.set_xlabel("mean active modes")
    for ax in (left, right):
        ax.set_ylabel("probe error vs fixed basis")
        ax.axhline(0.01, color="r", lw=0.8, ls="--")
        ax.grid(alpha=0.3, which="both")
    left.legend(fontsize=7)
    fig.suptitle("variable modal basis on rotor-cyclic: thresholds 1e-2 … 1e-8", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(run_tool(main, "bench_variable_basis.py"))
