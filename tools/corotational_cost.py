"""Cost of generalizedAlpha.corotationalFrame in the compiled loop: the free pinned rotor (tools/free_spin.py)
with and without it, wall time per step (median of repeats, alternated within one run) and Newton iterations per
step (the W = 0 iteration matrix serves as a modified-Newton matrix of the turning frame).

    python tools/corotational_cost.py [--modes 10] [--rpm 1000 3000] [--rho 0.9] [--dt 1e-4] [--t-end 0.5]
"""
import argparse
import json
import runpy
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
RPM = 2 * np.pi / 60


def run(model, rpm, rho, dt, t_end, corot, form="auto"):
    import fncf_exu.system as fs
    from fncf_exu.items.sensors import SensorBody
    tool = runpy.run_path(str(ROOT / "tools" / "free_spin.py"))
    w0 = rpm * RPM
    mbs = fs.MainSystem()
    body = mbs.AddObject(fs.ObjectFNCF(model, form, initialAngularVelocity=[0.0, 0.0, w0],
                                       initialModalCoordinates=tool["steady_deflection"](model, w0)))
    mbs.AddConstraint(fs.PinnedReference(body))
    spin = mbs.AddSensor(SensorBody(body, "AngularVelocity"))
    mbs.Assemble()
    s = fs.time_step_settings(dt, t_end)
    s.timeIntegration.generalizedAlpha.spectralRadius = rho
    s.timeIntegration.generalizedAlpha.corotationalFrame = corot
    start = time.perf_counter()
    result = fs.SolveDynamic(mbs, s)
    wall = time.perf_counter() - start
    n = s.timeIntegration.numberOfSteps
    return dict(wall_per_step=wall / n, loss=float(1 - result.sensor_values()[mbs.sensors[spin]][-1, -1] / w0),
                iterations_per_step=result.info["newton_iterations"] / n)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--modes", type=int, default=10)
    p.add_argument("--rpm", type=float, nargs="+", default=[1000, 3000])
    p.add_argument("--rho", type=float, default=0.9)
    p.add_argument("--dt", type=float, default=1e-4)
    p.add_argument("--t-end", type=float, default=0.5)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--out", default="out")
    args = p.parse_args(argv)
    import fncf_exu as fx
    model = fx.rotor_modal_model(args.modes)
    run(model, 1000, args.rho, args.dt, 0.01, True)          # compile / warm up
    rows = []
    for rpm in args.rpm:
        samples = {False: [], True: []}
        for _ in range(args.repeats):
            for corot in (False, True):
                samples[corot].append(run(model, rpm, args.rho, args.dt, args.t_end, corot))
        med = {c: float(np.median([x["wall_per_step"] for x in samples[c]])) for c in samples}
        row = dict(rpm=rpm, rho_inf=args.rho, us_per_step_landed=1e6 * med[False],
                   us_per_step_corotational=1e6 * med[True], ratio=med[True] / med[False],
                   iterations_landed=samples[False][0]["iterations_per_step"],
                   iterations_corotational=samples[True][0]["iterations_per_step"])
        rows.append(row)
        print(row, flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "corotational_cost.json").write_text(json.dumps(rows, indent=2))
    return rows


if __name__ == "__main__":
    main()
