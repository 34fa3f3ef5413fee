"""The damping and static-start figures of the README, measured (the tests check the same at tighter scope).

    python tools/bench_damping.py [--zeta 0.02] [--alpha 40] [--beta 1e-5]

1. Log decrement of a single mode (mode 1, 305 Hz) released from a deflection, FNCF, against
   2πζ/√(1−ζ²), at several dt.
2. Rayleigh (α, β): per-mode ratios from the free decay of 6 modes against α/(2ω) + βω/2.
3. Static start: SolveStatic against K δ = Φᵀf(0) (rotor-cyclic, 50 modes) and, under a constant load,
   the largest drift of δ over 0.1 s from it (damped and undamped).
"""
import argparse
import importlib.util
from pathlib import Path

import numpy as np


def _tests_helpers():
    spec = importlib.util.spec_from_file_location("test_damping", Path(__file__).resolve().parents[1] / "tests" /
                                                  "test_damping.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--zeta", type=float, default=0.02)
    p.add_argument("--alpha", type=float, default=40.0)
    p.add_argument("--beta", type=float, default=1e-5)
    args = p.parse_args(argv)
    import fncf_exu as fx
    import fncf_exu.system as fs
    from fncf_exu.rotor.cases import rotor_cyclic_system
    from fncf_exu.rotor.loads import NodalLoad
    h = _tests_helpers()
    model = fx.rotor_modal_model(50)
    out = {}
    expected = 2 * np.pi * args.zeta / np.sqrt(1 - args.zeta ** 2)
    print(f"1. single mode ({model.frequencies_hz[0]:.1f} Hz), zeta {args.zeta}: expected log decrement {expected:.6f}")
    for dt in (1e-4, 5e-5, 2e-5, 1e-5):
        t, delta = h.free_decay(model.truncated(1), [1e-4], dt, 0.04, dampingRatio=args.zeta)
        _, decrement, _ = h.damping_ratio_from_peaks(t, delta[:, 0])
        out[("decrement", dt)] = decrement
        print(f"   dt {dt:g} ({2 * np.pi / model.omega[0] / dt:.0f} steps/period): {decrement:.6f}, "
              f"{100 * (decrement / expected - 1):+.3f} %")
    m6 = model.truncated(6)
    ratios = args.alpha / (2 * m6.omega) + args.beta * m6.omega / 2
    t, delta = h.free_decay(m6, 1e-5 * np.ones(6), 5e-6, 0.02, rayleighDamping=(args.alpha, args.beta))
    print(f"2. Rayleigh alpha {args.alpha}, beta {args.beta}, dt 5e-6:")
    for k in range(6):
        measured = h.damping_ratio_from_peaks(t, delta[:, k])[0]
        out[("rayleigh", k)] = measured / ratios[k] - 1
        print(f"   mode {k + 1} ({m6.frequencies_hz[k]:.1f} Hz): expected {ratios[k]:.6f}, measured {measured:.6f} "
              f"({100 * (measured / ratios[k] - 1):+.3f} %)")
    mbs = rotor_cyclic_system(model, "compact", damping_ratio=args.zeta)
    static = fs.SolveStatic(mbs, fs.time_step_settings(1e-4, 0.1)).delta[0]
    ref = h._modal_load(model, mbs.load_list, 0.0) / model.omega ** 2
    print(f"3. static start, rotor-cyclic 50 modes: |δ − Ω⁻²Φᵀf(0)|max / |δ|max = "
          f"{np.abs(static - ref).max() / np.abs(ref).max():.2e}")
    direction = np.array([np.cos(3 * np.pi / 4), np.sin(3 * np.pi / 4)])
    for zeta in (0.0, args.zeta):
        load = NodalLoad(np.array([fx.PROBE_NODE]), np.ones(1), direction, lambda t: 10.0)
        mbs = rotor_cyclic_system(model, "compact", drive=h.AT_REST, loads=[load], damping_ratio=zeta)
        settings = fs.time_step_settings(1e-4, 0.1)
        static = fs.SolveStatic(mbs, settings).delta[0]
        result = fs.SolveDynamic(mbs, settings)
        drift = np.abs(result.delta[:result.completed] - static).max() / np.abs(static).max()
        first = np.abs(result.delta[0] - static).max() / np.abs(static).max()
        print(f"   constant 10 N at the probe, zeta {zeta}: first step {first:.1e}, "
              f"largest drift over 0.1 s {drift:.1e}")
    return out


if __name__ == "__main__":
    main()
