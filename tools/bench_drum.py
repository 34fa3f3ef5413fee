"""Cost split of rotor-drum: the whole coupled run against pymunk alone on the same scene.

    python tools/bench_drum.py [--t-end 1.0] [--repeats 3] [--coupling two-way|one-way] [--out DIR | --update-committed]

Each repeat runs, in this one process and alternately, (a) pymunk alone (no contact reading, no
structure) and (b) ``fncf-exu run rotor-drum --coupling C``: two-way (default; the proxy coupling with the modal
body stepped at every DEM step, fixed 50 modes) or one-way (the replay, variable basis), and reports the median of
(b)/(a) with the DEM / coupling / structure split of (b).
"""
import argparse
import json
import os
import statistics
import sys
import tempfile
import time

from fncf_exu.rotor.drum import DrumDEM, DrumSettings
from fncf_exu.app.run import RunOptions, run
from fncf_exu.app.tooling import add_output_options, output_dir, run_tool


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--t-end", type=float, default=1.0)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--modes", type=int, default=50)
    p.add_argument("--coupling", default="two-way", choices=["two-way", "one-way"])
    add_output_options(p, "bench_drum")
    args = p.parse_args(argv)
    out = output_dir(args, "bench_drum", quick=args.t_end != 1.0)
    rows = []
    load = [os.getloadavg()[0]]            # a shared machine: the 1-minute load average before and after
    for r in range(args.repeats):
        dem = DrumDEM(DrumSettings(), contacts="none")
        cpu = time.process_time()
        pymunk_only = dem.run_dem_only(args.t_end)
        pymunk_cpu = time.process_time() - cpu
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            basis = "variable" if args.coupling == "one-way" else "fixed"
            _, summary = run(RunOptions(scenario="rotor-drum", basis=basis, modes=args.modes, t_end=args.t_end,
                                        reference=basis == "fixed", rerun=False, progress=False,
                                        coupling=args.coupling), tmp)
            command = time.perf_counter() - start
        rows.append({"pymunk_only_s": pymunk_only, "coupled_loop_s": summary["wall_time_s"],
                     "dem_s": summary["dem_wall_time_s"], "coupling_s": summary["coupling_wall_time_s"],
                     "structure_s": summary["structure_wall_time_s"], "command_s": command,
                     "ratio": summary["wall_time_s"] / pymunk_only, "mean_active_modes": summary["mean_active_modes"],
                     **({"pymunk_only_cpu_s": pymunk_cpu, "coupled_loop_cpu_s": summary["loop_cpu_time_s"],
                         "cpu_ratio": summary["loop_cpu_time_s"] / pymunk_cpu} if "loop_cpu_time_s" in summary else {}),
                     **{f"{k}_s": v for k, v in summary.get("coupling_split_s", {}).items()}})
        print(json.dumps(rows[-1]), file=sys.stderr)
    load.append(os.getloadavg()[0])
    median = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
    per_step = 1e6 / round(args.t_end / DrumSettings().dem_dt)      # s → µs per DEM step
    split = (f" (proxies {median['proxies_s']:.2f} + contacts {median['contacts_s']:.2f} + books {median['books_s']:.2f})"
             if "proxies_s" in median else "")
    text = (f"rotor-drum --coupling {args.coupling}, {args.modes} modes, t_end {args.t_end:g} s, {args.repeats} alternating "
            f"repeats (medians): pymunk alone {median['pymunk_only_s']:.2f} s; coupled loop "
            f"{median['coupled_loop_s']:.2f} s = DEM with contact reading {median['dem_s']:.2f} s + coupling "
            f"{median['coupling_s']:.2f} s{split} + structure {median['structure_s']:.2f} s; ratio **{median['ratio']:.2f}×** "
            f"(all: {', '.join(format(r['ratio'], '.2f') for r in rows)}). Per DEM step: pymunk alone "
            f"{median['pymunk_only_s'] * per_step:.0f} µs, DEM {median['dem_s'] * per_step:.0f}, coupling "
            f"{median['coupling_s'] * per_step:.0f}, structure {median['structure_s'] * per_step:.0f}, the rest of the "
            f"loop {(median['coupled_loop_s'] - median['dem_s'] - median['coupling_s'] - median['structure_s']) * per_step:.0f}"
            f" µs. Load average {load[0]:.1f} → {load[1]:.1f} (2 cores, shared)."
            + (f" CPU time (process_time, the other helpers' load left out): pymunk alone "
               f"{median['pymunk_only_cpu_s']:.2f} s, coupled loop {median['coupled_loop_cpu_s']:.2f} s, ratio "
               f"**{median['cpu_ratio']:.2f}×** (all: {', '.join(format(r['cpu_ratio'], '.2f') for r in rows)})."
               if "cpu_ratio" in median else "") + "\n")
    (out / ("drum_cost.md" if args.coupling == "one-way" else "drum_cost_two_way.md")).write_text(text)
    print(text)
    return median, rows


if __name__ == "__main__":
    sys.exit(run_tool(main, "bench_drum.py"))
