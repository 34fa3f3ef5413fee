"""rotor-drum: the flexible rotor stirring 72 steel spheres in a drum (pymunk DEM contact loads).

The drum (inner radius 0.15 m) holds 72 spheres (r = 10 mm, steel). The spheres settle on the resting
rotor for 0.2 s; the rotor then spins up to 100 rpm by 0.3 s (SPEC §1, §6). pymunk runs the spheres
against a kinematic rotor; each structural step, the rotor contact impulses / dt, averaged over the
step, are mapped onto the FE boundary nodes (force and moment conserved) and drive the FNCF body with
a variable modal basis. The coupling is one way: the rotor's deformation does not change the DEM
geometry.

Run:  python scenarios/rotor_drum.py [--modes 50] [--t-end 1.0] [--dt 1e-4]
                                  [--damping-ratio 0.02] [--initial-state static|rest] [--seed 0]
"""
import argparse

import numpy as np

import fncf_exu as fx
from fncf_exu.solvers.basis import VariableBasis
from fncf_exu.rotor.drum import DrumDEM, DrumSettings
from fncf_exu.coupling.dem_loads import contact_history


STEADY_FROM_S = 0.4     # the spin-up ends at 0.3 s; the pile has rearranged by 0.4 s


def torque_text(history):
    """The mean contact moment on the rotor in steady spin, or why there is none."""
    steady = history.t > STEADY_FROM_S
    if not np.any(steady):
        return f"no mean drive torque (the steady spin starts at {STEADY_FROM_S:g} s; run with --t-end > {STEADY_FROM_S:g})"
    return f"mean drive torque after {STEADY_FROM_S:g} s {history.moment[steady].mean():.2f} N m"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--modes", type=int, default=50)
    parser.add_argument("--t-end", type=float, default=1.0)
    parser.add_argument("--dt", type=float, default=1e-4)
    parser.add_argument("--damping-ratio", type=float, default=0.02)
    parser.add_argument("--initial-state", default="static", choices=["static", "rest"])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    model = fx.rotor_modal_model(args.modes)
    drive = fx.RotorDrive()
    dem = DrumDEM(DrumSettings(dem_dt=args.dt, seed=args.seed), drive=drive, contacts="rotor")
    history = contact_history(dem, fx.rotor_mesh(), args.dt, args.t_end, progress=fx.print_progress)

    mbs = fx.MainSystem()
    body = mbs.AddObject(fx.ObjectFNCF(model, form="auto", dampingRatio=args.damping_ratio))
    mbs.AddConstraint(fx.PinnedReference(body))
    mbs.AddConstraint(fx.PrescribedRotation(drive, body))
    mbs.AddLoad(fx.LoadBodyNodalTable(history.nodes, history.t, history.nodal_forces, body))
    probe = mbs.AddSensor(fx.SensorNodeDeflection(fx.PROBE_NODE, body))
    mbs.Assemble()

    settings = fx.time_step_settings(args.dt, args.t_end)
    if args.initial_state == "static":
        fx.SolveStatic(mbs, settings)          # start from the equilibrium of the t = 0 loads
    result = fx.SolveDynamic(mbs, settings, basis=VariableBasis(args.modes, threshold_rel=1e-3),
                             progress=fx.print_progress)
    out = result.arrays()
    deflection = out["sensor_values"][:, probe]
    print(f"{history.mapped_steps} of {history.dem_steps} DEM steps touched the rotor, "
          f"{history.n_contacts.mean():.1f} contacts on average; {torque_text(history)}")
    print(f"max |probe deflection| = {1e3 * np.max(np.linalg.norm(deflection, axis=1)):.3f} mm with "
          f"{out['n_active'].mean():.1f} active modes on average; DEM {history.dem_wall_time_s:.1f} s, "
          f"coupling {history.coupling_wall_time_s:.1f} s, structure {result.info['wall_time_s']:.1f} s")
    return out, history


if __name__ == "__main__":
    main()
