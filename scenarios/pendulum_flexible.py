"""pendulum-flexible: a polyamide beam hinged at one end, released from horizontal under gravity (SPEC §11).

The beam (0.5 m × 0.02 m, 20 mm thick, E = 2.5 GPa) is meshed with 100 × 4 cells of linear triangles and
reduced to 10 free-free modes. Its left edge node set (uniform weights, Exudyn's MarkerSuperElementPosition)
is joined to ground by a revolute joint at the origin. Every item is built the Exudyn way, one ``Add*`` at a
time, so this script doubles as a template for your own system.

Run:  python scenarios/pendulum_flexible.py [--t-end 1.0] [--dt 1e-4] [--spectral-radius 1.0]
"""
import argparse

import numpy as np

import fncf_exu as fx
from fncf_exu.items.joint_revolute_2d import RevoluteJoint2D
from fncf_exu.items.load_mass_proportional import LoadMassProportional
from fncf_exu.items.markers import MarkerBodyPosition, MarkerSuperElementPosition
from fncf_exu.items.sensors import SensorEnergy, SensorNodeDeflection, SensorObject, SensorSuperElement
from fncf_exu.multibody_scenarios import PendulumFlexible


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t-end", type=float, default=1.0, help="end time [s]")
    parser.add_argument("--dt", type=float, default=1e-4, help="time step [s]")
    parser.add_argument("--spectral-radius", type=float, default=1.0, help="generalized-α ρ∞ [1]")
    args = parser.parse_args(argv)

    scenario = PendulumFlexible()
    model = scenario.beam.model()                        # mesh -> plane-stress M, K -> 10 free-free modes (cached)

    mbs = fx.MainSystem()
    beam = mbs.AddObject(fx.ObjectFNCF(model))           # planar scene: the compact form
    ground = mbs.AddObject(fx.ObjectGround())
    hinge = mbs.AddMarker(MarkerSuperElementPosition(beam, scenario.hinge_nodes(model)))
    pivot = mbs.AddMarker(MarkerBodyPosition(ground, (0.0, 0.0)))
    joint = mbs.AddObject(RevoluteJoint2D((pivot, hinge)))
    mbs.AddLoad(LoadMassProportional(beam, (0.0, -9.81)))
    tip = scenario.tip_node(model)
    s_deflection = mbs.AddSensor(SensorNodeDeflection(tip, beam))
    s_position = mbs.AddSensor(SensorSuperElement(bodyNumber=beam, meshNodeNumber=tip, outputVariableType="Position"))
    s_reaction = mbs.AddSensor(SensorObject(joint))
    s_energy = mbs.AddSensor(SensorEnergy("total"))
    mbs.Assemble()

    settings = fx.time_step_settings(args.dt, args.t_end)
    settings.timeIntegration.generalizedAlpha.spectralRadius = args.spectral_radius
    result = fx.SolveDynamic(mbs, settings)

    deflection = mbs.GetSensorStoredData(s_deflection)          # rows [t, x, y]
    position = mbs.GetSensorStoredData(s_position)
    reaction = mbs.GetSensorStoredData(s_reaction)
    energy = mbs.GetSensorStoredData(s_energy)[:, 1]
    drop = 9.81 * float(model.mass.sum() / 2) * 0.25             # rigid straight beam, horizontal to vertical
    print(f"{model.n_modes} modes, first {model.frequencies_hz[0]:.1f} Hz; {deflection.shape[0]} steps in "
          f"{result.info['wall_time_s']:.3f} s")
    print(f"tip at t_end: ({position[-1, 1]:.4f}, {position[-1, 2]:.4f}) m; max body-frame tip deflection "
          f"{1e3 * np.abs(deflection[:, 2]).max():.3f} mm")
    print(f"max hinge force {np.linalg.norm(reaction[:, 1:], axis=1).max():.2f} N; energy drift "
          f"{np.ptp(energy):.2e} J of {drop:.3f} J released by a rigid beam")
    print(f"max constraint residual {np.nanmax(result.constraint_residual):.1e}")
    return mbs, result


if __name__ == "__main__":
    main()
