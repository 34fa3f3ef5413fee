"""rotor-disc-3d: Exudyn's own FFRF test (TestModels/objectFFRFreducedOrderTest.py) with the FNCF body.

The model, exactly as Exudyn's test builds it (SPEC §14; files in fncf_exu/data/exudyn_rotor_disc, with
their license):
- a shaft with a disc from Abaqus (48 C3D8, 115 nodes, lumped mass 78.07 kg) read by Exudyn's
  FEMinterface, stiffness × 1e-2, 0.1 kg added at node 9 before the modes are computed;
- 8 free-free modes after the 6 rigid-body modes (104.4 … 284.2 Hz);
- the body starts at the origin spinning freely at 50 Hz about z, no drive, no gravity;
- two CartesianSpringDampers to ground on the mean of the 9 nodes of the planes z = 0 and z = 0.5
  (k = 2e8 N/m, d = 2e6 N s/m; no z stiffness at z = 0.5);
- sensor: global displacement of node 110, (0, 0, 0.25); generalized-α, modified Newton, h = 1e-4 s,
  t_end = 0.01 s; test value 0.01 × Σ|sensor data| (time column included), sampled every 1e-4 s.

``--solver fncf`` builds it with the FNCF body in its 3D form (``fncf_exu.multibody_rotor_disc``),
``--solver exudyn-ffrf`` with Exudyn's ``ObjectFFRFreducedOrder`` (``fncf_exu.bridges.exudyn_rotor_disc``).

Writes to --out: summary.json (test_result, omega_z_end, wall_time_s, …), result.npz (t,
sensor_displacement, sensor_angular_velocity on the test's 1e-4 s grid), displacement.png and
recording.rrd (``rerun out/rotor-disc-3d/recording.rrd``: the deformed surface mesh coloured by
|deformation|, and the sensors).

Run:  python scenarios/rotor_disc_3d.py [--solver fncf|exudyn-ffrf] [--dt 1e-4] [--spectral-radius 0.5]
                                        [--out out/rotor-disc-3d] [--no-rerun]
"""
import argparse
import sys

from fncf_exu.bridges import exudyn_rotor_disc as rd
from fncf_exu.errors import FncfError


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--solver", default="fncf", choices=["fncf", "exudyn-ffrf"])
    parser.add_argument("--dt", type=float, default=rd.STEP, help="time step [s]; must divide 1e-4 s")
    parser.add_argument("--spectral-radius", type=float, default=rd.SPECTRAL_RADIUS,
                        help="generalized-α ρ∞ (Exudyn's test: 0.5)")
    parser.add_argument("--out", default="out/rotor-disc-3d", help="output folder")
    parser.add_argument("--no-rerun", action="store_true", help="do not write recording.rrd")
    parser.add_argument("--exaggeration", type=float, default=None,
                        help="deformation scale of the drawn mesh (default: largest deformation at 10 %% of the size)")
    args = parser.parse_args(argv)

    from fncf_exu.app.rotor_disc_run import run_rotor_disc
    try:
        arrays, summary = run_rotor_disc(args.solver, args.dt, args.spectral_radius, args.out,
                                         rerun=not args.no_rerun, exaggeration=args.exaggeration)
    except FncfError as exc:
        print(f"rotor_disc_3d.py: error: {exc}", file=sys.stderr)
        return 2
    print(f"{summary['solver']}: test_result {summary['test_result']:.15g} (Exudyn's reference at dt 1e-4, "
          f"ρ∞ 0.5: {summary['exudyn_reference_test_result']:.15g})")
    print(f"omega_z(t_end) {summary['omega_z_end']:.6f} rad/s (start {summary['omega_z_start']:.6f}), "
          f"{summary['wall_time_s']:.3f} s for {summary['steps']} steps; outputs in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
