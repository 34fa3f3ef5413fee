"""``fncf-exu`` command line: ``run`` a scenario, or compute and look at the ``modes``."""
import argparse
import json
import sys
import warnings
from pathlib import Path

from fncf_exu.errors import FncfError, SettingsError

MATERIAL_HELP = ("material of the body: a preset (polyamide, steel, aluminium) or E,nu,rho,thickness in "
                 "Pa, 1, kg/m^3, m")


def _parser():
    fmt = argparse.ArgumentDefaultsHelpFormatter
    p = argparse.ArgumentParser(prog="fncf-exu", description=__doc__, formatter_class=fmt)
    sub = p.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="simulate a scenario and write result.npz, summary.json, deflection.png",
                         formatter_class=fmt, allow_abbrev=False)
    run.add_argument("scenario", choices=["rotor-cyclic", "rotor-drum", "rotor-spin", "pendulum-flexible",
                                          "slider-crank-flexible", "rotor-disc-3d", "sphere-impact"])
    run.add_argument("--solver", default="fncf", choices=["fncf", "exudyn-fncf", "exudyn-ffrf"],
                     help="this package's solver, the FNCF body inside Exudyn, or Exudyn's FFRF body")
    run.add_argument("--form", default="auto", choices=["auto", "3d", "planar", "compact"],
                     help="FNCF coordinates (auto: compact on a planar scene)")
    run.add_argument("--modes", type=int, default=50, help="number of free-free modes [1]")
    run.add_argument("--basis", default="fixed", choices=["fixed", "variable"], help="modal basis")
    run.add_argument("--material", default="polyamide", help=MATERIAL_HELP)
    run.add_argument("--threshold-abs", type=float, default=None,
                     help="variable basis: drop modes below this energy [J]")
    run.add_argument("--threshold-rel", type=float, default=None,
                     help="variable basis: drop modes below this fraction of the flexible energy [1] "
                          "(1e-3 if neither threshold is given)")
    run.add_argument("--energy", default="modal", choices=["modal", "seed"],
                     help="variable basis: per-mode energy, local modal energy or the seed's eq. (3) summed per mode")
    run.add_argument("--reactivation", default="predictive", choices=["predictive", "seed"],
                     help="variable basis: wake modes from their predicted load energy, or all modes for one "
                          "step when the flexible energy rises (seed)")
    run.add_argument("--hysteresis", type=float, default=10.0,
                     help="variable basis, predictive: drop below threshold/hysteresis [1]")
    run.add_argument("--dwell-periods", type=float, default=1.0,
                     help="variable basis, predictive: minimum active time [periods of the mode]")
    run.add_argument("--no-reference", action="store_true",
                     help="variable basis: skip the fixed-basis reference run (no error, no figure2.png)")
    run.add_argument("--no-rerun", action="store_true", help="do not write recording.rrd")
    run.add_argument("--exaggeration", type=float, default=None,
                     help="deformation scale of the scene [1]; default automatic: the largest deflection draws "
                          "at 10 %% of the rotor radius (at most ×200); a larger value is capped there, with a note")
    run.add_argument("--dem-dt", type=float, default=1e-4, help="rotor-drum: pymunk step [s]; --dt must be a multiple")
    run.add_argument("--seed", type=int, default=0, help="rotor-drum: initial sphere arrangement")
    run.add_argument("--scene-rate", type=float, default=60.0,
                     help="scene frames per second of simulated time [1/s]")
    run.add_argument("--checkpoint-every", type=float, default=0.0,
                     help="write DIR/checkpoint.npz every this many seconds of simulated time [s] (0: never)")
    run.add_argument("--resume", action="store_true",
                     help="continue the run in --out DIR from its last checkpoint, with its saved options")
    run.add_argument("--rpm", type=float, default=1000.0,
                     help="rotor-spin: final spin [rev/min], reached from rest by a C² ramp over 0.1 s; no load")
    run.add_argument("--coupling", default=None, choices=["rigid", "one-way", "two-way"],
                     help="rotor-drum / sphere-impact: DEM coupling (rotor-drum default one-way, sphere-impact two-way)")
    run.add_argument("--dt", type=float, default=1e-4, help="time step [s]")
    run.add_argument("--t-end", type=float, default=1.0, help="end time [s]")
    run.add_argument("--spectral-radius", type=float, default=0.9,
                     help="generalized-α spectral radius ρ∞ at infinite frequency [1]")
    run.add_argument("--damping-ratio", type=float, default=None, metavar="Z",
                     help="modal damping ratio ζ of every mode [1] (default 0.02; 0 if --rayleigh is given)")
    run.add_argument("--rayleigh", type=float, nargs=2, default=None, metavar=("A", "B"),
                     help="Rayleigh damping α [1/s] + β [s]·ω_k² on the modal coordinates")
    run.add_argument("--initial-state", default="static", choices=["static", "rest"],
                     help="static: equilibrium of the t = 0 loads (SolveStatic); rest: undeformed")
    run.add_argument("--drive", default="linear", choices=["linear", "smooth"],
                     help="ω ramp 0.2–0.3 s: linear (the paper's), or smooth (C², 10τ³−15τ⁴+6τ⁵)")
    run.add_argument("--out", default=None, help="output folder (default: out/SCENARIO)")
    run.add_argument("--quiet", action="store_true", help="no progress line")

    p.run_parser = run
    modes = sub.add_parser("modes", help="compute the free-free modes; write modes.npz and modes.png",
                           formatter_class=fmt)
    modes.add_argument("--modes", type=int, default=50, help="number of free-free modes [1]")
    modes.add_argument("--mesh", default=None, help="a meshio-readable 2D triangle mesh (default: the rotor)")
    modes.add_argument("--length-unit", default="m", choices=["m", "cm", "mm"],
                       help="unit of the --mesh coordinates")
    modes.add_argument("--material", default="polyamide", help=MATERIAL_HELP)
    modes.add_argument("--out", default="out/modes", help="output folder")
    return p


def _given(parser, argv):
    """dest names of the options written on the command line (abbreviations are off for ``run``)."""
    tokens = [a.split("=", 1)[0] for a in argv if a.startswith("--")]
    out = set()
    for action in parser._actions:
        if any(s in tokens for s in action.option_strings):
            out.add(action.dest)
    return out


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "run":
            return _run(args, _given(parser.run_parser, argv))
        return _modes(args)
    except FncfError as err:
        print(f"fncf-exu: error: {type(err).__name__}: {err}", file=sys.stderr)
        return 2


def read_mesh_warning(path, length_unit="m", prog="fncf-exu"):
    """read_mesh, with its units warning printed at once as one line on stderr."""
    from fncf_exu.fem.mesh import MeshUnitsWarning, read_mesh
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", MeshUnitsWarning)
        mesh = read_mesh(path, length_unit=length_unit)
    for w in caught:
        if issubclass(w.category, MeshUnitsWarning):
            print(f"{prog}: warning: {w.message}", file=sys.stderr)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return mesh


# CLI dests that are not RunOptions fields, or are named differently
_NOT_OPTIONS = {"command", "scenario", "out", "resume"}
_RENAMED = {"no_reference": "reference", "no_rerun": "rerun", "quiet": "progress"}


def _run(args, given):
    from fncf_exu.app.run import RunOptions, flag, inert_message, inert_options, run
    args.out = args.out or f"out/{args.scenario}"
    from fncf_exu.app.multibody_run import SCENARIO_DEFAULTS
    for name, value in SCENARIO_DEFAULTS.get(args.scenario, {}).items():
        if name not in given:
            setattr(args, name, value)
    options = RunOptions(scenario=args.scenario, solver=args.solver, form=args.form, modes=args.modes,
                         basis=args.basis, dt=args.dt, t_end=args.t_end,
                         spectral_radius=args.spectral_radius, threshold_abs=args.threshold_abs,
                         threshold_rel=args.threshold_rel, energy=args.energy, reactivation=args.reactivation,
                         hysteresis=args.hysteresis, dwell_periods=args.dwell_periods,
                         reference=not args.no_reference, rerun=not args.no_rerun,
                         exaggeration=args.exaggeration, dem_dt=args.dem_dt, seed=args.seed,
                         scene_rate=args.scene_rate, checkpoint_every=args.checkpoint_every,
                         progress=not args.quiet, material=args.material, damping_ratio=args.damping_ratio,
                         rayleigh=None if args.rayleigh is None else tuple(args.rayleigh),
                         initial_state=args.initial_state, drive=args.drive, rpm=args.rpm, coupling=args.coupling)
    fields = {_RENAMED.get(d, d) for d in given} - _NOT_OPTIONS
    if args.resume:
        ignored = sorted(fields - {"progress"})
        if ignored:
            raise SettingsError(f"--resume continues with the options saved in {args.out}/options.json; "
                                f"{', '.join(flag(n) for n in ignored)} cannot change them")
    else:
        inert = inert_options(options, fields)
        if inert:
            raise SettingsError(inert_message(inert))
    _, summary = run(options, args.out, resume=args.resume)
    keys = ("solver", "form", "basis", "modes", "steps", "wall_time_s", "mean_active_modes",
            "max_constraint_residual", "probe_deflection_max_m", "probe_error_vs_fixed", "reference_wall_time_s",
            "dem_wall_time_s", "coupling_wall_time_s", "mean_contacts", "steady_deflection_m", "test_result",
            "omega_z_end", "coupling")
    print(json.dumps({k: summary[k] for k in keys if k in summary}))
    if summary.get("scene_exaggeration_note"):
        print(f"note: {summary['scene_exaggeration_note']}")
    files = [f for f in ("result.npz", "summary.json", "deflection.png", "displacement.png", "figure2.png", "recording.rrd",
                         "contact_force.npz", "scene.png", "energy.png", "impact.png")
             if (Path(args.out) / f).exists()]
    print(f"wrote {', '.join(files)} in {args.out}")
    return 0


def _modes(args):
    from fncf_exu.fem.modal import free_free_modes, save_modes_npz
    from fncf_exu.rotor.model import rotor_modal_model
    from fncf_exu.app.plots import plot_modes
    from fncf_exu.app.run import check_output_dir, parse_material
    material = parse_material(args.material)
    if args.mesh is None and args.length_unit != "m":
        raise SettingsError("--length-unit applies only to a --mesh file")
    out = check_output_dir(args.out)
    model = rotor_modal_model(args.modes, material=material) if args.mesh is None else \
        free_free_modes(read_mesh_warning(args.mesh, args.length_unit), material, n_modes=args.modes)
    save_modes_npz(model, out / "modes.npz")
    plot_modes(model, out / "modes.png")
    freqs = ", ".join(f"{f:.1f}" for f in model.frequencies_hz[:6])
    print(f"{model.n_nodes} nodes, {model.triangles.shape[0]} triangles, {model.n_modes} modes; "
          f"first frequencies [Hz]: {freqs}; mode {model.n_modes}: {model.frequencies_hz[-1]:.1f} Hz")
    print(f"wrote {out / 'modes.npz'} and {out / 'modes.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
