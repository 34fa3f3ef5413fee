"""Two-way rotor-drum on the FNCF backend: variable basis against the fixed 50 modes (same seed).

    python tools/drum_fncf_basis.py [--t-end 1.0] [--seed 0] [--threshold-rel 1e-3] [--out DIR]

Chaos: the two runs' sphere paths part once a contact differs; the probe deflection is compared only over the
window where every sphere of the two runs is still within ``--agree`` of its twin, as the relative RMS of the
deflection there. The default, 1 µm (1e-4 of a sphere radius, 1 % of the RMS probe deflection), is the size of the
boundary change a dropped mode makes: a larger separation means the contact sequence itself has changed, and the
comparison then measures chaos, not the basis. The table gives the windows of 0.1 mm … 0.1 µm beside it. Also the
modes in use and the structure's wall-time ratio. Writes fncf_basis.md/json.
"""
import argparse
import json
import sys
import time

import numpy as np

from fncf_exu.app.tooling import add_output_options, output_dir, run_tool


def drum_run(model, seed, t_end, basis=None, unresolved="quasi-static"):
    from fncf_exu.coupling.fncf_structure import FNCFStructure
    from fncf_exu.rotor.drive import RotorDrive
    from fncf_exu.rotor.drum import DrumSettings, initial_sphere_positions
    from fncf_exu.rotor.mesher import PROBE_NODE, RotorGeometry, rotor_mesh
    from fncf_exu.rotor.two_way import CoupledDrum
    settings, geometry = DrumSettings(seed=seed), RotorGeometry()
    structure = FNCFStructure(model, RotorDrive(), settings.dem_dt, 0.02, t_end=t_end, basis=basis(structure_modes(
        model, settings.dem_dt, unresolved)) if basis else None, unresolved=unresolved)
    drum = CoupledDrum(settings, structure, rotor_mesh(geometry), geometry, initial_sphere_positions(settings, geometry),
                       "two-way")
    rec = {"t": [], "probe": [], "spheres": [], "active": []}

    def record(d):
        if d.n_steps % 10 == 0:
            rec["t"].append(d.t)
            rec["probe"].append(structure.node_deflection(PROBE_NODE))
            rec["spheres"].append(d.sphere_states()[0].copy())
            rec["active"].append(structure.active_modes.size)
    start = time.perf_counter()
    drum.run(t_end, callback=record)
    out = {k: np.array(v) for k, v in rec.items()}
    out.update(wall=time.perf_counter() - start, structure_wall=drum.wall_time["structure"],
               coupling_wall=drum.wall_time["coupling"], books=drum.books.summary(drum.books.summary()["drive_work_j"]),
               n_body=structure.n_body)
    return out


def window_error(fixed, var, apart, agree):
    """(end of the window where every sphere pair is within ``agree``, the probe deflection's relative RMS over it,
    the variable run's mean active modes there)."""
    over = np.flatnonzero(apart > agree)
    k = int(over[0]) if over.size else apart.size
    if k == 0:
        return 0.0, None, None
    d_f, d_v = fixed["probe"][:k], var["probe"][:k]
    err = float(np.sqrt(np.mean(np.sum((d_v - d_f) ** 2, axis=1)) / np.mean(np.sum(d_f ** 2, axis=1))))
    return float(fixed["t"][k - 1]), err, float(np.mean(var["active"][:k]))


def structure_modes(model, dt, unresolved):
    if unresolved == "integrated":
        return model.n_modes
    return max(1, int(np.sum(np.asarray(model.omega) * dt <= 1.0)))


def main(argv=None):
    from fncf_exu.rotor.model import rotor_modal_model
    from fncf_exu.solvers.basis import VariableBasis
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--t-end", type=float, default=1.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threshold-rel", type=float, default=1e-3)
    p.add_argument("--agree", type=float, default=1e-6)
    p.add_argument("--unresolved", default="quasi-static", choices=["quasi-static", "integrated"])
    add_output_options(p, "fncf_basis")
    args = p.parse_args(argv)
    out = output_dir(args, "fncf_basis", quick=args.t_end != 1.0)
    model = rotor_modal_model(50)
    fixed = drum_run(model, args.seed, args.t_end, unresolved=args.unresolved)
    var = drum_run(model, args.seed, args.t_end, lambda m: VariableBasis(m, threshold_rel=args.threshold_rel),
                   unresolved=args.unresolved)
    n = min(fixed["t"].size, var["t"].size)
    apart = np.max(np.linalg.norm(fixed["spheres"][:n] - var["spheres"][:n], axis=2), axis=1)
    windows = {f"{a:g}": window_error(fixed, var, apart, a) for a in sorted({args.agree, 1e-4, 1e-5, 1e-6, 1e-7})}
    until, err, active = windows[f"{args.agree:g}"]
    summary = {"seed": args.seed, "t_end_s": args.t_end, "unresolved": args.unresolved,
               "modes_in_fncf_body": fixed["n_body"], "threshold_rel": args.threshold_rel, "agree_m": args.agree,
               "paths_agree_until_s": until, "probe_relative_rms_in_window": err,
               "mean_active_modes_in_window": active,
               "windows": {a: {"paths_agree_until_s": w[0], "probe_relative_rms": w[1], "mean_active_modes": w[2]}
                           for a, w in windows.items()},
               "mean_active_modes": float(np.mean(var["active"])),
               "min_active_modes": int(np.min(var["active"])), "structure_wall_fixed_s": fixed["structure_wall"],
               "structure_wall_variable_s": var["structure_wall"],
               "structure_speed_ratio": fixed["structure_wall"] / var["structure_wall"],
               "wall_fixed_s": fixed["wall"], "wall_variable_s": var["wall"],
               "residual_rel_fixed": fixed["books"].get("residual_rel"), "residual_rel_variable": var["books"].get("residual_rel"),
               "sphere_separation_end_m": float(apart[n - 1])}
    (out / "fncf_basis.json").write_text(json.dumps(summary, indent=2))
    text = "\n".join(f"- {k}: {v}" for k, v in summary.items() if k != "windows") + "\n"
    text += "\n| paths agree to [m] | until [s] | probe relative RMS | mean active modes |\n|---|---|---|---|\n"
    text += "".join(f"| {a} | {w['paths_agree_until_s']:.4f} | {w['probe_relative_rms']:.2e} | {w['mean_active_modes']:.2f} |\n"
                    for a, w in summary["windows"].items() if w["probe_relative_rms"] is not None)
    (out / "fncf_basis.md").write_text(text)
    print(text)
    return summary


if __name__ == "__main__":
    sys.exit(run_tool(main, "drum_fncf_basis.py"))
