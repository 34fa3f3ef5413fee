"""The dt-converged solution of a case: Richardson extrapolation from fine steps, cached on disk.

    python tools/reference.py [--modes 50] [--t-end 1.0] [--dt 1e-4] [--levels 4 8 16]
                              [--damping-ratio Z | --rayleigh A B] [--initial-state static|rest]
                              [--drive linear|smooth] [--spectral-radius 0.9]
                              [--compare 4e-4 2e-4 1e-4 5e-5] [--out out/reference] [--force]

FNCF, fixed basis, compact form, rotor-cyclic, run at dt/L for each level L (the output grid is ``--dt``).
Generalized-α is second order, so from the two finest levels u_a (dt/a) and u_b (dt/b = dt/(2a))
R = u_b + (u_b − u_a)/3. With three levels the printout also gives the observed order
log2(‖u_1 − u_2‖/‖u_2 − u_3‖) and the error estimate of R: ‖R − R'‖, R' the extrapolation of the two
coarser levels (conservative: it is the error of R', the worse of the two).
``--compare`` runs the same case with the fixed basis at each given dt and prints its relative RMS
error against R (the dt needed for 1 % and 0.1 %).
rotor-drum has no reference of this kind: its loads are only known at the DEM step.
The cache key is every option that shapes the run; the cache is ``--out/<key>.npz``.
"""
import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np

KEY_FIELDS = ("scenario", "modes", "t_end", "spectral_radius", "initial_state", "drive")


def _options(**kwargs):
    from fncf_exu.app.run import RunOptions
    options = RunOptions(**kwargs)
    options.validate()
    return options


def cache_key(options, dt, levels):
    from fncf_exu.errors import SettingsError
    if options.scenario != "rotor-cyclic":
        raise SettingsError(f"no converged reference for {options.scenario!r}: its loads are only known at the "
                            f"DEM step (compare against the fixed 50-mode run at the same dt)")
    zeta, rayleigh = options.damping()
    fields = {k: getattr(options, k) for k in KEY_FIELDS}
    fields.update(damping_ratio=zeta, rayleigh=rayleigh, dt=dt, levels=list(levels), basis="fixed", form="compact",
                  solver="fncf", version=2)
    text = json.dumps(fields, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16], fields


def probe_history(options, dt, model=None, solver="fncf"):
    """(t, probe deflection (N, 2), wall s) of the case with the fixed basis at step dt (``solver`` fncf, or
    exudyn-ffrf: Exudyn's FFRF body with the same modal damping and the same static start)."""
    from fncf_exu.rotor.cases import rotor_cyclic_system
    from fncf_exu.rotor.model import rotor_modal_model
    from fncf_exu.system import SolveDynamic, SolveStatic, time_step_settings
    model = model or rotor_modal_model(options.modes)
    zeta, rayleigh = options.damping()
    mbs = rotor_cyclic_system(model, "compact", drive=options.make_drive(), damping_ratio=zeta, rayleigh=rayleigh)
    settings = time_step_settings(dt, options.t_end)
    settings.timeIntegration.generalizedAlpha.spectralRadius = options.spectral_radius
    if options.initial_state == "static":
        SolveStatic(mbs, settings)
    if solver == "exudyn-ffrf":
        from fncf_exu.bridges.exudyn import run_exudyn_ffrf
        from fncf_exu.rotor.mesher import PROBE_NODE
        obj = mbs.objects[0]
        out = run_exudyn_ffrf(model, mbs.drive_function, mbs.load_list, PROBE_NODE, dt, options.t_end,
                              spectral_radius=options.spectral_radius, damping=obj.modal_damping(),
                              initial_modal_coordinates=obj.initialModalCoordinates,
                              initial_modal_velocities=obj.initialModalVelocities)
        return out["t"], out["probe_deflection"], out["wall_time_s"]
    result = SolveDynamic(mbs, settings)
    a = result.arrays()
    return a["t"], a["sensor_values"][:, 0, :], result.info["wall_time_s"]


def relative_rms(deflection, reference):
    from fncf_exu.app.run import relative_rms as rr
    return rr(deflection, reference)


def on_grid(t, x, t_grid):
    """x at the times t_grid (each must be one of t, to 1e-9 of a step)."""
    dt = t[1] - t[0] if t.size > 1 else t[0]
    idx = np.rint((t_grid - t[0]) / dt).astype(int)
    if idx.min() < 0 or idx.max() >= t.size or not np.allclose(t[idx], t_grid, rtol=0, atol=1e-9 * dt + 1e-15):
        raise ValueError("the grids do not nest")
    return x[idx]


def error_against(reference, t, deflection):
    """Relative RMS error of a run (t, deflection) against a reference, on the times both have."""
    t_ref, x_ref = reference["t"], reference["probe_deflection"]
    if t.size <= t_ref.size:
        return relative_rms(deflection, on_grid(t_ref, x_ref, t))
    return relative_rms(on_grid(t, deflection, t_ref), x_ref)


def converged_reference(options, dt=1e-4, levels=(4, 8, 16), cache_dir="out/reference", force=False, log=None):
    """The Richardson-extrapolated probe deflection on the grid of step dt; cached. Returns a dict with
    t, probe_deflection, error_estimate (relative RMS; NaN with two levels), observed_order, level_errors."""
    levels = tuple(int(x) for x in levels)
    if len(levels) < 2 or any(b != 2 * a for a, b in zip(levels, levels[1:])):
        raise ValueError(f"levels must double, e.g. 8 16 or 4 8 16, got {levels}")
    key, fields = cache_key(options, dt, levels)
    path = Path(cache_dir) / f"{key}.npz"
    if path.exists() and not force:
        data = np.load(path)
        return {k: data[k] for k in data.files} | {"cached": True, "path": str(path)}
    from fncf_exu.rotor.model import rotor_modal_model
    model = rotor_modal_model(options.modes)
    runs, walls = [], []
    for level in levels:
        t0 = time.perf_counter()
        t, x, wall = probe_history(options, dt / level, model)
        t_grid = dt * np.arange(1, int(round(options.t_end / dt)) + 1)
        runs.append(on_grid(t, x, t_grid))
        walls.append(wall)
        if log:
            log(f"  level dt/{level} = {dt / level:.4g} s: {t.size} steps, {time.perf_counter() - t0:.1f} s")
    extrapolate = lambda coarse, fine: fine + (fine - coarse) / 3.0
    R = extrapolate(runs[-2], runs[-1])
    level_errors = np.array([relative_rms(u, R) for u in runs])
    order = np.nan
    estimate = np.nan
    if len(runs) >= 3:
        d1 = relative_rms(runs[-3], runs[-2])
        d2 = relative_rms(runs[-2], runs[-1])
        order = float(np.log2(d1 / d2)) if d2 > 0 else np.inf
        estimate = relative_rms(extrapolate(runs[-3], runs[-2]), R)
    out = {"t": t_grid, "probe_deflection": R, "error_estimate": np.float64(estimate),
           "observed_order": np.float64(order), "level_errors": level_errors, "levels": np.array(levels),
           "fine_wall_s": np.array(walls), "fields": json.dumps(fields)}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, **out)
    tmp.replace(path)
    return out | {"cached": False, "path": str(path)}


def _parser():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--modes", type=int, default=50)
    p.add_argument("--t-end", type=float, default=1.0)
    p.add_argument("--dt", type=float, default=1e-4, help="output grid (and the base of the levels)")
    p.add_argument("--levels", type=int, nargs="+", default=[4, 8, 16])
    p.add_argument("--damping-ratio", type=float, default=None)
    p.add_argument("--rayleigh", type=float, nargs=2, default=None)
    p.add_argument("--initial-state", default="static", choices=["static", "rest"])
    p.add_argument("--drive", default="linear", choices=["linear", "smooth"])
    p.add_argument("--spectral-radius", type=float, default=0.9)
    p.add_argument("--compare", type=float, nargs="*", default=[], help="fixed-basis runs at these dt, against R")
    p.add_argument("--solvers", nargs="+", default=["fncf"], choices=["fncf", "exudyn-ffrf"],
                   help="the --compare runs: fncf and/or exudyn-ffrf (then also their gap at the same dt)")
    p.add_argument("--out", default="out/reference")
    p.add_argument("--force", action="store_true", help="recompute even if cached")
    return p


def main(argv=None):
    args = _parser().parse_args(argv)
    options = _options(scenario="rotor-cyclic", modes=args.modes, t_end=args.t_end,
                       spectral_radius=args.spectral_radius, damping_ratio=args.damping_ratio,
                       rayleigh=None if args.rayleigh is None else tuple(args.rayleigh),
                       initial_state=args.initial_state, drive=args.drive)
    zeta, rayleigh = options.damping()
    print(f"rotor-cyclic, {args.modes} modes, t_end {args.t_end} s, zeta {zeta}, rayleigh {rayleigh}, "
          f"start {args.initial_state}, drive {args.drive}, grid dt {args.dt:g}, levels {args.levels}")
    ref = converged_reference(options, args.dt, args.levels, args.out, args.force, log=print)
    print(f"reference {'(cached) ' if ref['cached'] else ''}{ref['path']}")
    for level, err in zip(ref["levels"], ref["level_errors"]):
        print(f"  dt/{int(level)}: relative RMS against R {err:.3e}")
    print(f"  observed order {float(ref['observed_order']):.3f}; error estimate of R {float(ref['error_estimate']):.2e}"
          f" (relative RMS)")
    rows = []
    for dt in args.compare:
        runs = {}
        for solver in args.solvers:
            t, x, wall = probe_history(options, dt, solver=solver)
            runs[solver] = x
            err = error_against(ref, t, x)
            rows.append({"solver": solver, "dt": dt, "error": err, "wall_s": wall})
            print(f"  {solver} fixed {args.modes} modes, dt {dt:g}: error against R {err:.3e} ({100 * err:.3f} %), "
                  f"stepping {wall:.2f} s")
        if len(runs) == 2:
            print(f"  fncf vs exudyn-ffrf at dt {dt:g}: {relative_rms(runs['fncf'], runs['exudyn-ffrf']):.3e}")
    return ref, rows


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
