"""Cost of generalizedAlpha.corotationalFrame in the compiled loop: the free pinned rotor (tools/free_spin.py)
with and without it, wall time per step (median of repeats, alternated within one run) and Newton iterations per
step (the W = 0 iteration matrix serves as a modified-Newton matrix of the turning frame).

``--driven``: generalizedAlpha.corotationalDrive instead, on rotor-cyclic (50 modes, dt 1e-4, 1 s, the case of
tools/bench_projection.py, 100 rpm after its ramp) and on the driven rotor spun up to each --rpm (smooth ramp over
0.1 s, no load, --modes); per-pair ratios on/off of wall and CPU time, their medians, and the probe's relative RMS
change. On a loaded machine run it with OPENBLAS_NUM_THREADS=1 (threaded inverses then wait for cores).

    python tools/corotational_cost.py [--modes 10] [--rpm 1000 3000] [--rho 0.9] [--dt 1e-4] [--t-end 0.5]
                                      [--driven] [--repeats 5]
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


def run_driven(model, corot, rpm=None, rho=0.9, dt=1e-4, t_end=1.0):
    """rotor-cyclic (rpm None) or the spun-up rotor without load: wall per step, iterations per step, probe."""
    import fncf_exu.system as fs
    from fncf_exu.rotor.cases import rotor_cyclic_system
    from fncf_exu.rotor.drive import SmoothRotorDrive
    if rpm is None:
        mbs = rotor_cyclic_system(model)
    else:
        mbs = rotor_cyclic_system(model, drive=SmoothRotorDrive(omega_max=rpm * RPM), loads=[])
    s = fs.time_step_settings(dt, t_end)
    s.timeIntegration.generalizedAlpha.spectralRadius = rho
    s.timeIntegration.generalizedAlpha.corotationalDrive = corot
    s.timeIntegration.generalizedAlpha.corotationalDriveThreshold = 0.0    # at every spin: the scheme's own cost
    cpu = time.process_time()
    result = fs.SolveDynamic(mbs, s)
    cpu = time.process_time() - cpu            # the run's CPU time (set-up included): steadier on a shared machine
    n = s.timeIntegration.numberOfSteps
    return dict(wall_per_step=result.info["wall_time_s"] / n, cpu_per_step=cpu / n,
                iterations_per_step=result.info["newton_iterations"] / n, probe=result.arrays()["sensor_values"][:, 0, :])


def main_driven(args):
    import fncf_exu as fx
    from fncf_exu.app.run import relative_rms
    rows = []
    cases = [("rotor-cyclic, 50 modes", fx.rotor_modal_model(50), None, 0.9, 1.0)] + \
        [(f"spin-up to {rpm:g} rpm, {args.modes} modes", fx.rotor_modal_model(args.modes), rpm, args.rho, args.t_end)
         for rpm in args.rpm]
    for name, model, rpm, rho, t_end in cases:
        run_driven(model, True, rpm, rho, args.dt, 0.01)          # compile / warm up
        samples = {False: [], True: []}
        for rep in range(args.repeats):
            for corot in ((True, False) if rep % 2 else (False, True)):
                samples[corot].append(run_driven(model, corot, rpm, rho, args.dt, t_end))
        ratios = [a["wall_per_step"] / b["wall_per_step"] for a, b in zip(samples[True], samples[False])]
        cpu_ratios = [a["cpu_per_step"] / b["cpu_per_step"] for a, b in zip(samples[True], samples[False])]
        row = dict(case=name, rho_inf=rho, dt=args.dt, t_end=t_end,
                   us_per_step_landed=1e6 * float(np.median([x["wall_per_step"] for x in samples[False]])),
                   us_per_step_corotational=1e6 * float(np.median([x["wall_per_step"] for x in samples[True]])),
                   median_ratio=float(np.median(ratios)), ratios=[round(x, 4) for x in ratios],
                   median_cpu_ratio=float(np.median(cpu_ratios)), cpu_ratios=[round(x, 4) for x in cpu_ratios],
                   iterations_landed=samples[False][0]["iterations_per_step"],
                   iterations_corotational=samples[True][0]["iterations_per_step"],
                   probe_relative_rms_change=float(relative_rms(samples[True][0]["probe"], samples[False][0]["probe"])))
        rows.append(row)
        print(row, flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "corotational_cost_driven.json").write_text(json.dumps(rows, indent=2))
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--modes", type=int, default=10)
    p.add_argument("--rpm", type=float, nargs="+", default=[1000, 3000])
    p.add_argument("--rho", type=float, default=0.9)
    p.add_argument("--dt", type=float, default=1e-4)
    p.add_argument("--t-end", type=float, default=0.5)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--out", default="out")
    p.add_argument("--driven", action="store_true", help="generalizedAlpha.corotationalDrive on driven rotors")
    args = p.parse_args(argv)
    if args.driven:
        return main_driven(args)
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
