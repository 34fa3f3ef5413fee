"""Stepping wall time of the multibody scenarios with the FNCF core against their Exudyn FFRF twins, at the
same step and ρ∞, alternating repeats in one process; medians and ratios (issue 8's speed line). Also the process
CPU time of each whole run, set-up included on both sides (on a shared machine less noisy than wall time).

    python tools/bench_multibody.py [--repeats 5] [--dt 1e-4] [--out out/bench-multibody]
"""
import argparse
import json
import statistics
import time
from pathlib import Path


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--dt", type=float, default=1e-4, help="time step [s]")
    p.add_argument("--out", default="out/bench-multibody")
    args = p.parse_args(argv)
    from fncf_exu.bridges import exudyn_multibody as em
    from fncf_exu.multibody_scenarios import (PendulumFlexible, SliderCrankFlexible, pendulum_flexible_system,
                                              slider_crank_flexible_system)
    from fncf_exu.system import SolveDynamic, time_step_settings

    cases = {"pendulum-flexible": (PendulumFlexible(), pendulum_flexible_system, em.run_pendulum_flexible_ffrf, 1.0),
             "slider-crank-flexible": (SliderCrankFlexible(), slider_crank_flexible_system,
                                       em.run_slider_crank_flexible_ffrf, 0.9)}
    rows = {}
    for name, (scenario, make, ffrf, rho) in cases.items():
        model = (scenario.beam if hasattr(scenario, "beam") else scenario.rod).model()

        def fncf(project=True):
            s = time_step_settings(args.dt, scenario.t_end)
            s.timeIntegration.generalizedAlpha.spectralRadius = rho
            s.timeIntegration.generalizedAlpha.projectVelocityAcceleration = project
            return SolveDynamic(make(model, scenario), s).info["wall_time_s"]

        def exudyn():
            return ffrf(model, scenario, args.dt, scenario.t_end, spectral_radius=rho)["wall_time_s"]

        runs = {"fncf": fncf, "fncf, no projection": lambda: fncf(False), "exudyn-ffrf": exudyn}
        for f in runs.values():
            f()                                          # compile and cache once
        times = {k: [] for k in runs}
        cpu = {k: [] for k in runs}
        for r in range(args.repeats):
            for k in (list(runs) if r % 2 == 0 else list(runs)[::-1]):
                c0 = time.process_time()
                times[k].append(runs[k]())
                cpu[k].append(time.process_time() - c0)
        med = {k: statistics.median(v) for k, v in times.items()}
        med_cpu = {k: statistics.median(v) for k, v in cpu.items()}
        rows[name] = {"t_end_s": scenario.t_end, "spectral_radius": rho, "median_s": med, "all_s": times,
                      "ffrf_over_fncf": med["exudyn-ffrf"] / med["fncf"],
                      "ffrf_over_fncf_no_projection": med["exudyn-ffrf"] / med["fncf, no projection"],
                      "cpu_total_median_s": med_cpu, "cpu_total_all_s": cpu,
                      "cpu_total_ffrf_over_fncf": med_cpu["exudyn-ffrf"] / med_cpu["fncf"]}
        print(f"{name}: fncf {med['fncf']:.3f} s, fncf without projection {med['fncf, no projection']:.3f} s, "
              f"exudyn-ffrf {med['exudyn-ffrf']:.3f} s: FFRF/FNCF {rows[name]['ffrf_over_fncf']:.2f} "
              f"({rows[name]['ffrf_over_fncf_no_projection']:.2f} without projection); CPU of the whole runs "
              f"{med_cpu['fncf']:.3f} / {med_cpu['exudyn-ffrf']:.3f} s: {rows[name]['cpu_total_ffrf_over_fncf']:.2f}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_multibody.json").write_text(json.dumps({"dt_s": args.dt, "cases": rows}, indent=2))


if __name__ == "__main__":
    main()
