"""Wall time of the Exudyn FFRF twins of pendulum-flexible and slider-crank-flexible.

    python tools/bench_multibody_ffrf.py [--dt 1e-4] [--repeats 3] [--quick] [--out out/bench-multibody]

Median SolveDynamic wall time of each scenario at its full t_end (``--quick``: 0.05 s), with the
energy drift of the pendulum and the slider's deviation from the rigid closed form. Writes
``multibody_ffrf.json``; the FNCF runs compare their own times against these, measured in one run.
"""
import argparse
import json
import statistics
from pathlib import Path

import numpy as np

from fncf_exu.bridges.exudyn_multibody import (run_pendulum_flexible_ffrf,
                                               run_slider_crank_flexible_ffrf)
from fncf_exu.multibody_scenarios import PendulumFlexible, SliderCrankFlexible


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dt", type=float, default=1e-4)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--spectral-radius", type=float, default=1.0)
    p.add_argument("--quick", action="store_true")
    p.add_argument("--out", default="out/bench-multibody")
    args = p.parse_args(argv)
    pendulum, crank = PendulumFlexible(), SliderCrankFlexible()
    cases = {"pendulum-flexible": (run_pendulum_flexible_ffrf, pendulum.beam.model(), pendulum),
             "slider-crank-flexible": (run_slider_crank_flexible_ffrf, crank.rod.model(), crank)}
    summary = {}
    for name, (run, model, scenario) in cases.items():
        t_end = 0.05 if args.quick else scenario.t_end
        walls, result = [], None
        for _ in range(args.repeats):
            result = run(model, scenario, dt=args.dt, t_end=t_end, spectral_radius=args.spectral_radius)
            walls.append(result["wall_time_s"])
        row = {"dt": args.dt, "t_end": t_end, "steps": result["steps"], "n_modes": model.n_modes,
               "n_nodes": model.n_nodes, "wall_time_s": walls, "median_wall_time_s": statistics.median(walls),
               "newton_iterations": result["newton_iterations"]}
        if "total_energy" in result:
            released = float(np.max(result["initial_energy"] - result["potential_energy"]))
            row["energy_drift_rel_released"] = float(
                np.max(np.abs(result["total_energy"] - result["initial_energy"])) / released)
        else:
            th = result["crank_angle"]
            r, l = scenario.crank_length, scenario.rod.length
            x = r * np.cos(th) + np.sqrt(l ** 2 - (r * np.sin(th)) ** 2)
            row["slider_error_rel_crank"] = float(np.max(np.abs(result["slider_x"] - x)) / r)
        summary[name] = row
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "multibody_ffrf.json").write_text(json.dumps(summary, indent=2))
    return summary


if __name__ == "__main__":
    for key, row in main().items():
        print(key, json.dumps(row))
