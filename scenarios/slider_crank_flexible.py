"""slider-crank-flexible: a rigid crank drives a flexible steel connecting rod and a slider (SPEC §11).

Crank: 0.15 m, 0.5 kg, a rigid body in natural coordinates, its angle prescribed: at rest, then a C² ramp to
150 rad/s over 0.1 s. Rod: steel, 0.30 m × 8 mm × 8 mm, 150 × 4 cells, 8 free-free modes, joined by revolute
joints on its end node sets to the crank pin and to the slider, a 0.25 kg point mass on a prismatic joint
along x. No gravity.

Run:  python scenarios/slider_crank_flexible.py [--t-end 0.5] [--dt 1e-4] [--spectral-radius 0.9]
"""
import argparse

import numpy as np

import fncf_exu as fx
from fncf_exu.multibody_scenarios import SliderCrankFlexible, slider_crank_flexible_system


def slider_closed_form(theta, r, l):
    """The rigid slider-crank's slider position, x = r cos θ + sqrt(l² − r² sin² θ)."""
    return r * np.cos(theta) + np.sqrt(l ** 2 - (r * np.sin(theta)) ** 2)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t-end", type=float, default=0.5, help="end time [s]")
    parser.add_argument("--dt", type=float, default=1e-4, help="time step [s]")
    parser.add_argument("--spectral-radius", type=float, default=0.9, help="generalized-α ρ∞ [1]")
    args = parser.parse_args(argv)

    scenario = SliderCrankFlexible()
    model = scenario.rod.model()
    mbs = slider_crank_flexible_system(model, scenario)      # the items, one Add* each: see its source
    settings = fx.time_step_settings(args.dt, args.t_end)
    settings.timeIntegration.generalizedAlpha.spectralRadius = args.spectral_radius
    result = fx.SolveDynamic(mbs, settings)

    mid = mbs.GetSensorStoredData(mbs.sensors[mbs.sensor_names["mid_span_deflection"]])
    slider = mbs.GetSensorStoredData(mbs.sensors[mbs.sensor_names["slider_position"]])
    theta = np.array([scenario.drive.angle(t) for t in slider[:, 0]])
    rigid = slider_closed_form(theta, scenario.crank_length, scenario.rod.length)
    print(f"{model.n_modes} modes, first {model.frequencies_hz[0]:.1f} Hz; {mid.shape[0]} steps in "
          f"{result.info['wall_time_s']:.3f} s")
    print(f"max mid-span deflection {1e3 * np.abs(mid[:, 2]).max():.3f} mm; slider off the rigid closed form by "
          f"at most {np.abs(slider[:, 1] - rigid).max() / scenario.crank_length:.2e} crank lengths")
    print(f"max constraint residual {np.nanmax(result.constraint_residual):.1e}")
    return mbs, result


if __name__ == "__main__":
    main()
