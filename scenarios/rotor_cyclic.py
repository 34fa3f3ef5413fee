"""rotor-cyclic: the flexible rotor of Peeters et al. under four cyclic paddle forces.

A rotor (848 nodes, 1560 linear triangles, polyamide) is reduced to free-free modes and
simulated as an FNCF body: pinned at its hub, held at rest until 0.2 s, spun up to 100 rpm by
0.3 s. Each paddle carries F_j(t) = F0·½(1 − cos(2π f_c t + jπ/2)), F0 = 10 N, f_c = 20 Hz,
normal to the paddle and against the rotation (SPEC §1). Node 430 is the probe.

Run:  python scenarios/rotor_cyclic.py [--modes 50] [--t-end 1.0] [--dt 1e-4]
                                  [--damping-ratio 0.02] [--initial-state static|rest]
"""
import argparse

import numpy as np

import fncf_exu as fx


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--modes", type=int, default=50)
    parser.add_argument("--t-end", type=float, default=1.0)
    parser.add_argument("--dt", type=float, default=1e-4)
    parser.add_argument("--damping-ratio", type=float, default=0.02)
    parser.add_argument("--initial-state", default="static", choices=["static", "rest"])
    args = parser.parse_args(argv)

    model = fx.rotor_modal_model(args.modes)                 # cached on disk after the first run
    geometry = fx.RotorGeometry()
    mesh = fx.rotor_mesh(geometry)

    mbs = fx.MainSystem()
    # planar scene -> compact form; modal damping ratio ζ on every mode (SPEC §12)
    body = mbs.AddObject(fx.ObjectFNCF(model, form="auto", dampingRatio=args.damping_ratio))
    mbs.AddConstraint(fx.PinnedReference(body))
    mbs.AddConstraint(fx.PrescribedRotation(fx.RotorDrive(), body))
    for load in fx.rotor_cyclic_loads(mesh, geometry, F0=10.0, frequency=20.0):
        mbs.AddLoad(fx.LoadBodyNodal(load, body))
    probe = mbs.AddSensor(fx.SensorNodeDeflection(fx.PROBE_NODE, body))
    mbs.Assemble()

    settings = fx.SimulationSettings()
    settings.timeIntegration.endTime = args.t_end
    settings.timeIntegration.numberOfSteps = int(round(args.t_end / args.dt))
    settings.timeIntegration.generalizedAlpha.spectralRadius = 0.9

    if args.initial_state == "static":
        fx.SolveStatic(mbs, settings)          # start from the equilibrium of the t = 0 loads
    result = fx.SolveDynamic(mbs, settings, progress=fx.print_progress)
    out = result.arrays()
    deflection = out["sensor_values"][:, probe]
    print(f"form {mbs.form}, {model.n_modes} modes, first frequencies "
          f"{np.round(model.frequencies_hz[:3], 1)} Hz")
    print(f"max |probe deflection| = {1e3 * np.max(np.linalg.norm(deflection, axis=1)):.4f} mm, "
          f"max constraint residual = {np.max(out['constraint_residual']):.2e}, "
          f"{result.info['wall_time_s']:.2f} s for {result.info['steps']} steps")
    return out


if __name__ == "__main__":
    main()
