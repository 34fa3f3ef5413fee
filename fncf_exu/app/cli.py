"""``fncf-exu`` command line: ``run`` a scenario, or compute and look at the ``modes``."""
import argparse
import json
import sys
from pathlib import Path

from fncf_exu.errors import FncfError


def _parser():
    p = argparse.ArgumentParser(prog="fncf-exu", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="simulate a scenario and write result.npz, summary.json, deflection.png")
    run.add_argument("scenario", choices=["rotor-cyclic", "rotor-drum", "rotor-spin"])
    run.add_argument("--solver", default="fncf", choices=["fncf", "exudyn-fncf", "exudyn-ffrf"])
    run.add_argument("--form", default="auto", choices=["auto", "3d", "planar", "compact"])
    run.add_argument("--modes", type=int, default=50)
    run.add_argument("--basis", default="fixed", choices=["fixed", "variable"])
    run.add_argument("--threshold-abs", type=float, default=None, help="drop modes below this energy [J]")
    run.add_argument("--threshold-rel", type=float, default=None,
                     help="drop modes below this fraction of the flexible energy (default 1e-3 if no threshold given)")
    run.add_argument("--energy", default="modal", choices=["modal", "seed"],
                     help="per-mode energy: local modal energy, or the seed's eq. (3) summed per mode")
    run.add_argument("--reactivation", default="predictive",
                     help="seed (all modes for one step when the flexible energy rises) or predictive")
    run.add_argument("--hysteresis", type=float, default=10.0, help="predictive: drop below threshold/hysteresis")
    run.add_argument("--dwell-periods", type=float, default=1.0, help="predictive: minimum active time, in periods")
    run.add_argument("--no-reference", action="store_true",
                     help="variable basis: skip the fixed-basis reference run (no error, no figure2.png)")
    run.add_argument("--no-rerun", action="store_true", help="do not write recording.rrd")
    run.add_argument("--exaggeration", type=float, default=200.0, help="deformation scale in the rerun scene")
    run.add_argument("--dem-dt", type=float, default=1e-4, help="rotor-drum: pymunk step; --dt must be a multiple")
    run.add_argument("--seed", type=int, default=0, help="rotor-drum: initial sphere arrangement")
    run.add_argument("--scene-rate", type=float, default=60.0, help="scene frames per second of simulated time")
    run.add_argument("--checkpoint-every", type=float, default=0.0,
                     help="write DIR/checkpoint.npz every this many seconds of simulated time")
    run.add_argument("--resume", action="store_true",
                     help="continue the run in --out DIR from its last checkpoint, with its saved options")
    run.add_argument("--rpm", type=float, default=1000.0,
                     help="rotor-spin: final spin, reached from rest by a C² ramp over 0.1 s; no load")
    run.add_argument("--dt", type=float, default=1e-4)
    run.add_argument("--t-end", type=float, default=1.0)
    run.add_argument("--spectral-radius", type=float, default=0.9)
    run.add_argument("--out", default=None, help="output folder (default out/SCENARIO)")
    run.add_argument("--quiet", action="store_true", help="no progress line")

    modes = sub.add_parser("modes", help="compute the free-free modes; write modes.npz and modes.png")
    modes.add_argument("--modes", type=int, default=50)
    modes.add_argument("--mesh", default=None, help="a meshio-readable 2D triangle mesh (default: the rotor)")
    modes.add_argument("--out", default="out/modes")
    return p


def main(argv=None):
    args = _parser().parse_args(argv)
    try:
        if args.command == "run":
            return _run(args)
        return _modes(args)
    except FncfError as err:
        print(f"fncf-exu: error: {type(err).__name__}: {err}", file=sys.stderr)
        return 2


def _run(args):
    from fncf_exu.app.run import RunOptions, run
    args.out = args.out or f"out/{args.scenario}"
    options = RunOptions(scenario=args.scenario, solver=args.solver, form=args.form, modes=args.modes,
                         basis=args.basis, dt=args.dt, t_end=args.t_end,
                         spectral_radius=args.spectral_radius, threshold_abs=args.threshold_abs,
                         threshold_rel=args.threshold_rel, energy=args.energy, reactivation=args.reactivation,
                         hysteresis=args.hysteresis, dwell_periods=args.dwell_periods,
                         reference=not args.no_reference, rerun=not args.no_rerun,
                         exaggeration=args.exaggeration, dem_dt=args.dem_dt, seed=args.seed,
                         scene_rate=args.scene_rate, checkpoint_every=args.checkpoint_every,
                         progress=not args.quiet, rpm=args.rpm)
    _, summary = run(options, args.out, resume=args.resume)
    keys = ("solver", "form", "basis", "modes", "steps", "wall_time_s", "mean_active_modes",
            "max_constraint_residual", "probe_deflection_max", "probe_error_vs_fixed", "reference_wall_time_s",
            "dem_wall_time_s", "coupling_wall_time_s", "mean_contacts", "steady_deflection_m")
    print(json.dumps({k: summary[k] for k in keys if k in summary}))
    files = [f for f in ("result.npz", "summary.json", "deflection.png", "figure2.png", "recording.rrd",
                         "contact_force.npz", "scene.png")
             if (Path(args.out) / f).exists()]
    print(f"wrote {', '.join(files)} in {args.out}")
    return 0


def _modes(args):
    from fncf_exu.fem.modal import free_free_modes, save_modes_npz
    from fncf_exu.rotor.model import rotor_modal_model
    from fncf_exu.fem.mesh import read_mesh
    from fncf_exu.app.plots import plot_modes
    model = rotor_modal_model(args.modes) if args.mesh is None else free_free_modes(read_mesh(args.mesh),
                                                                                     n_modes=args.modes)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    save_modes_npz(model, out / "modes.npz")
    plot_modes(model, out / "modes.png")
    freqs = ", ".join(f"{f:.1f}" for f in model.frequencies_hz[:6])
    print(f"{model.n_nodes} nodes, {model.triangles.shape[0]} triangles, {model.n_modes} modes; "
          f"first frequencies [Hz]: {freqs}; mode {model.n_modes}: {model.frequencies_hz[-1]:.1f} Hz")
    print(f"wrote {out / 'modes.npz'} and {out / 'modes.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
