"""Free spin: loss of angular velocity over 1 s, FNCF against Exudyn's FFRF body (SPEC §10, §14).

The rotor (10 modes by default), pinned at its centre, no drive, no load, starts at ω_z = R rpm
(ObjectFNCF.initialAngularVelocity, consistent q̇: ρ̇ = ω dρ/dθ, γ̇ = δ ρ̇) in its steady
centrifugal deflection δ = ω²(Ω² − ω²)⁻¹ΦᵀMX, so that ω stays constant in the exact solution (a body
starting undeformed would slow down physically as it stretches); Exudyn's ObjectFFRFreducedOrder
(rigid node with Euler parameters) starts the same. Both generalized-α with the same ρ∞ and h. The
table reports 1 − ω(t_end)/ω(0) for FNCF co-rotational (generalizedAlpha.corotationalFrame, with the
projection), FNCF with the projection, FNCF without it (the landed index-3 scheme) and Exudyn, all at t_end.

    python tools/free_spin.py [--quick] [--modes 10] [--dt 1e-4] [--t-end 1.0] [--out out]
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
RPM = 2 * np.pi / 60


def steady_deflection(model, omega):
    c = model.Phi.T @ (model.mass @ model.nodes.ravel())
    return omega ** 2 * c / (model.omega ** 2 - omega ** 2)


def fncf_free_spin(model, rpm, rho, dt, t_end, form="auto", project=True, corotational=False):
    """(ω_z(t_end), result) of the free FNCF spin; a divergence comes back as (nan, error)."""
    import fncf_exu.system as fs
    from fncf_exu.items.sensors import SensorBody
    from fncf_exu.errors import SolverDivergenceError
    mbs = fs.MainSystem()
    body = mbs.AddObject(fs.ObjectFNCF(model, form, initialAngularVelocity=[0.0, 0.0, rpm * RPM],
                                       initialModalCoordinates=steady_deflection(model, rpm * RPM)))
    mbs.AddConstraint(fs.PinnedReference(body))
    spin = mbs.AddSensor(SensorBody(body, "AngularVelocity"))
    mbs.Assemble()
    s = fs.time_step_settings(dt, t_end)
    s.timeIntegration.generalizedAlpha.spectralRadius = rho
    s.timeIntegration.generalizedAlpha.projectVelocityAcceleration = project
    s.timeIntegration.generalizedAlpha.corotationalFrame = corotational
    try:
        result = fs.SolveDynamic(mbs, s)
    except SolverDivergenceError as err:
        return float("nan"), err
    return float(result.sensor_values()[mbs.sensors[spin]][-1, -1]), result


def table(model, rpms, rhos, dt, t_end, exudyn=True, form="auto"):
    from fncf_exu.bridges.exudyn import run_exudyn_ffrf_free_spin
    rows = []
    for rpm in rpms:
        for rho in rhos:
            w0 = rpm * RPM
            cor, _ = fncf_free_spin(model, rpm, rho, dt, t_end, form, corotational=True)
            on, _ = fncf_free_spin(model, rpm, rho, dt, t_end, form)
            off, _ = fncf_free_spin(model, rpm, rho, dt, t_end, form, project=False)
            row = dict(rpm=rpm, rho_inf=rho, loss_fncf_corotational=1 - cor / w0, loss_fncf=1 - on / w0,
                       loss_fncf_landed=1 - off / w0)
            if exudyn:
                from fncf_exu.errors import SolverDivergenceError
                try:
                    ref = run_exudyn_ffrf_free_spin(model, w0, dt, t_end, rho,
                                                    initial_modal_coordinates=steady_deflection(model, w0))
                    row["loss_exudyn_ffrf"] = float(1 - ref["omega_z"][-1] / w0)
                except SolverDivergenceError:        # Exudyn's own Newton gives up
                    row["loss_exudyn_ffrf"] = float("nan")
            rows.append(row)
            print(row, flush=True)
    return rows


def markdown(rows, modes, dt, t_end):
    lines = [f"Free spin, {modes} modes, dt {dt:g} s, {t_end:g} s, no load: relative loss of ω_z, 1 − ω(t_end)/ω(0)",
             "", "| rpm | ρ∞ | FNCF co-rotational | FNCF (projection) | FNCF landed (no projection) | "
             "Exudyn FFRF (Euler parameters) |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['rpm']:g} | {r['rho_inf']:g} | {r['loss_fncf_corotational']:.2e} | {r['loss_fncf']:.2e} | "
                     f"{r['loss_fncf_landed']:.2e} | "
                     f"{r.get('loss_exudyn_ffrf', float('nan')):.2e} |")
    return "\n".join(lines).replace("nan", "diverged") + "\n"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="one point, 0.1 s")
    p.add_argument("--modes", type=int, default=10)
    p.add_argument("--dt", type=float, default=1e-4)
    p.add_argument("--t-end", type=float, default=1.0)
    p.add_argument("--out", default="out")
    p.add_argument("--form", default="auto")
    args = p.parse_args(argv)
    import fncf_exu as fx
    model = fx.rotor_modal_model(args.modes)
    rpms, rhos, t_end = ([1000], [0.9], 0.1) if args.quick else ([100, 1000, 3000], [0.5, 0.9, 1.0], args.t_end)
    rows = table(model, rpms, rhos, args.dt, t_end, form=args.form)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tag = "" if args.form == "auto" else f"_{args.form}"
    (out / f"free_spin{tag}.json").write_text(json.dumps(rows, indent=2))
    (out / f"free_spin{tag}.md").write_text(markdown(rows, args.modes, args.dt, t_end))
    print(markdown(rows, args.modes, args.dt, t_end))
    return rows


if __name__ == "__main__":
    main()
