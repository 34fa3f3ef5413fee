"""rotor-drum one-way vs two-way: the table of SPEC §13 (seeds 0 and 1), the comparison figure and the rigid limit.

    python tools/drum_two_way.py [--t-end 1.0] [--seeds 0 1] [--out DIR]

Runs ``fncf-exu run rotor-drum --coupling one-way`` (today's replay, fixed 50 modes) and ``--coupling two-way``
per seed, writes ``drum_two_way.md`` (max / RMS probe deflection, peak contact force, mean drive torque after
0.3 s, support / weight while settling, energy residuals) and ``drum_two_way.png``; then the rigid limit
(E × 1e4, 0.3 s, seed 0): relative RMS of the sphere positions (per 60 Hz scene frame) and of the probe deflection;
and the rigid limit on one FNCF body (:func:`rigid_same_body`): two-way against the coupled one-way (the kinematic
rotor loading the same structure), raw and one DEM step apart, beside one-way against itself at 200 pymunk iterations.
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

from fncf_exu.app.run import RunOptions, relative_rms, run
from fncf_exu.app.tooling import add_output_options, output_dir, run_tool
from fncf_exu.rotor.drum import DrumSettings

STIFF = "2.5e13,0.39,1140.0,0.020"      # polyamide with E × 1e4
# the rigid limit on one FNCF body: the coupled one-way at 50 and 200 pymunk iterations, and two-way
SAME_BODY_RUNS = (("one-way", 50), ("one-way", 200), ("two-way", 50))


def one_way_measures(out, arrays, t_end):
    from fncf_exu.coupling.dem_loads import ContactHistory
    h = ContactHistory.load(Path(out) / "contact_force.npz")
    s = DrumSettings()
    weight = s.n_spheres * s.sphere_mass * s.gravity
    d = arrays["probe_deflection"]
    after = h.t > 0.3
    return {"t": arrays["t"], "probe": d, "force": h.force, "torque": -h.moment,
            "max_m": float(np.max(np.linalg.norm(d, axis=1))), "rms_m": float(np.sqrt(np.mean(np.sum(d * d, axis=1)))),
            "peak_force_n": float(np.max(np.linalg.norm(h.force, axis=1))),
            "mean_torque_nm": float(np.mean(-h.moment[after])) if after.any() else None,
            "support": float(-np.mean(h.force[h.t <= 0.2, 1]) / weight)}


def two_way_measures(arrays, summary):
    d = arrays["probe_deflection"]
    return {"t": arrays["t"], "probe": d, "force": arrays["force"], "torque": arrays["drive_torque"],
            "max_m": summary["probe_deflection_max_m"], "rms_m": summary["probe_deflection_rms_m"],
            "peak_force_n": float(np.max(np.linalg.norm(arrays["force"], axis=1))),
            "mean_torque_nm": summary["mean_drive_torque_nm"], "support": summary["support_over_weight_settling"],
            "residual_rel": summary["energy_audit"]["residual_rel"]}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--t-end", type=float, default=1.0)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    p.add_argument("--rigid-t-end", type=float, default=0.3)
    add_output_options(p, "drum_two_way")
    args = p.parse_args(argv)
    out = output_dir(args, "drum_two_way", quick=args.t_end != 1.0)
    results = {}
    for seed in args.seeds:
        for coupling in ("one-way", "two-way"):
            d = out / f"seed{seed}_{coupling}"
            d.mkdir(parents=True, exist_ok=True)
            arrays, summary = run(RunOptions(scenario="rotor-drum", coupling=coupling, seed=seed, t_end=args.t_end,
                                             rerun=False, progress=False), d)
            results[seed, coupling] = one_way_measures(d, arrays, args.t_end) if coupling == "one-way" else \
                two_way_measures(arrays, summary)
            results[seed, coupling]["wall_time_s"] = summary["wall_time_s"]
            print(seed, coupling, {k: v for k, v in results[seed, coupling].items() if np.ndim(v) == 0},
                  file=sys.stderr)
    rows = ["| seed | coupling | max probe deflection [mm] | RMS [mm] | peak contact force [N] | mean drive torque "
            "t > 0.3 s [N m] | support / weight, t ≤ 0.2 s | energy residual (% of drive work) |",
            "|---|---|---|---|---|---|---|---|"]
    for (seed, coupling), r in results.items():
        res = r.get("residual_rel")
        rows.append(f"| {seed} | {coupling} | {1e3 * r['max_m']:.3f} | {1e3 * r['rms_m']:.3f} | {r['peak_force_n']:.1f} | "
                    f"{r['mean_torque_nm']:.3f} | {r['support']:.3f} | "
                    f"{'—' if res is None else format(100 * res, '+.2f')} |")
    text = "\n".join(rows) + "\n"
    # the rigid limit
    rig = {}
    for coupling in ("one-way", "two-way"):
        d = out / f"rigid_{coupling}"
        d.mkdir(parents=True, exist_ok=True)
        rig[coupling] = run(RunOptions(scenario="rotor-drum", coupling=coupling, material=STIFF, t_end=args.rigid_t_end,
                                       rerun=False, progress=False), d)
    from fncf_exu.app.run import load_frames
    frames, _ = load_frames(out / "rigid_one-way" / "dem_frames.npz")
    a2 = rig["two-way"][0]
    n = min(len(frames), a2["frame_t"].size)
    x1 = np.array([f["spheres"] for f in frames[:n]])
    x2 = a2["frame_spheres"][:n]
    pos_rms = float(np.sqrt(np.mean(np.sum((x1 - x2) ** 2, axis=2))))
    s = DrumSettings()
    probe = relative_rms(a2["probe_deflection"], rig["one-way"][0]["probe_deflection"][:a2["t"].size])
    text += (f"\nRigid limit (E × 1e4, seed 0, {args.rigid_t_end:g} s): sphere positions differ by {1e3 * pos_rms:.4f} mm "
             f"RMS over {n} scene frames ({pos_rms / s.drum_radius:.2e} of the drum radius, "
             f"{pos_rms / s.sphere_radius:.2e} sphere radii); probe deflection relative RMS {probe:.2%}; two-way "
             f"energy residual {100 * rig['two-way'][1]['energy_audit']['residual_rel']:+.3f} % of the drive work.\n")
    text += solver_floor(n_frames=n, frames=frames, x2=x2)
    text += rigid_same_body(args.rigid_t_end)
    text += rigid_settling_by_dt()
    (out / "drum_two_way.md").write_text(text)
    plot(results, out / "drum_two_way.png")
    (out / "drum_two_way.json").write_text(json.dumps(
        {f"{k[0]}_{k[1]}": {n: v for n, v in r.items() if np.ndim(v) == 0} for k, r in results.items()}, indent=2))
    print(text)
    return results


def solver_floor(n_frames, frames, x2, t_end=0.1):
    """pymunk's own iteration error on the one-way drum (50 against 200 solver iterations): the floor under which
    two sphere paths cannot be told apart; and the two-way rigid limit's difference at the same times."""
    from fncf_exu.coupling.modal_structure import ModalStructure
    from fncf_exu.rotor.drive import RotorDrive
    from fncf_exu.rotor.drum import initial_sphere_positions
    from fncf_exu.rotor.mesher import RotorGeometry, rotor_mesh
    from fncf_exu.rotor.model import rotor_modal_model
    from fncf_exu.rotor.two_way import CoupledDrum
    settings, geometry = DrumSettings(seed=0), RotorGeometry()
    start = initial_sphere_positions(settings, geometry)
    every = int(round(1.0 / 60.0 / settings.dem_dt * 2))
    paths = {}
    for iterations in (50, 200):
        d = CoupledDrum(settings, ModalStructure(rotor_modal_model(10), RotorDrive(), settings.dem_dt), rotor_mesh(),
                        geometry, start, "rigid", iterations=iterations)
        rec = []
        d.run(t_end, every=every, callback=lambda dd: rec.append((dd.t, dd.sphere_states()[0])))
        paths[iterations] = rec
    rows = []
    for (t, a), (_, b) in zip(paths[50], paths[200]):
        k = int(np.argmin([abs(f["t"] - t) for f in frames[:n_frames]]))
        x1 = np.array(frames[k]["spheres"])
        rows.append(f"{t:.3f} s: {1e3 * np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))):.4f} mm (pymunk 50 vs 200 "
                    f"iterations) / {1e3 * np.sqrt(np.mean(np.sum((x1 - x2[k]) ** 2, axis=1))):.4f} mm (two-way rigid "
                    f"limit vs one-way at t = {frames[k]['t']:.3f} s)")
    return "\nRMS sphere-position differences: " + "; ".join(rows) + ".\n"


def _same_body_runs(t_end, dem_dt, every, couplings):
    """{(coupling, iterations): (probe every DEM step, sphere positions every ``every`` steps)} on the E × 1e4
    FNCF body, seed 0."""
    from fncf_exu.app.run import parse_material
    from fncf_exu.coupling.fncf_structure import FNCFStructure
    from fncf_exu.rotor.cases import PROBE_NODE
    from fncf_exu.rotor.drive import RotorDrive
    from fncf_exu.rotor.drum import initial_sphere_positions
    from fncf_exu.rotor.mesher import RotorGeometry, rotor_mesh
    from fncf_exu.rotor.model import rotor_modal_model
    from fncf_exu.rotor.two_way import CoupledDrum
    settings, geometry = DrumSettings(seed=0, dem_dt=dem_dt), RotorGeometry()
    model = rotor_modal_model(50, material=parse_material(STIFF))
    start = initial_sphere_positions(settings, geometry)
    runs = {}
    for coupling, iterations in couplings:
        structure = FNCFStructure(model, RotorDrive(), dem_dt, 0.02, t_end=t_end)
        d = CoupledDrum(settings, structure, rotor_mesh(geometry), geometry, start, coupling, iterations=iterations)
        probe, frames = [], []

        def record(dd, st=structure):
            probe.append(st.node_deflection(PROBE_NODE))
            if dd.n_steps % every == 0:
                frames.append(dd.sphere_states()[0].copy())
        d.run(t_end, callback=record)
        runs[coupling, iterations] = (np.array(probe), np.array(frames))
    return runs


def rigid_settling_by_dt(dts=(1e-4, 5e-5, 2.5e-5), t_end=0.1):
    """The settling (rotor at rest) of :func:`rigid_same_body` at three DEM steps: two-way against one-way (as
    recorded, on the 1e-4 grid, and one DEM step apart) beside one-way at 200 against 50 pymunk iterations."""
    rows = []
    for dt in dts:
        n = int(round(t_end / dt))
        runs = _same_body_runs(t_end, dt, n, SAME_BODY_RUNS)
        (p1, x1), (p200, x200), (p2, x2) = runs["one-way", 50], runs["one-way", 200], runs["two-way", 50]
        k = int(round(1e-4 / dt))
        apart = lambda x: 1e3 * float(np.sqrt(np.mean(np.sum((x[-1] - x1[-1]) ** 2, axis=1))))
        rows.append(f"| {dt:g} | {relative_rms(p2[k - 1::k], p1[k - 1::k]):.2%} | {relative_rms(p2[1:], p1[:-1]):.2%} | "
                    f"{relative_rms(p200, p1):.2%} | {apart(x2):.4f} | {apart(x200):.4f} |")
    return ("\nRigid-limit settling on one FNCF body (0 … %g s, rotor at rest), by DEM step:\n\n| dem-dt [s] | two-way vs "
            "one-way, probe | one DEM step apart | one-way 200 vs 50 iterations, probe | sphere paths apart at the end, "
            "two-way [mm] | one-way 200 vs 50 [mm] |\n|---|---|---|---|---|---|\n" % t_end) + "\n".join(rows) + "\n"


def rigid_same_body(t_end, settle=0.2):
    """The rigid limit with one structural model on both sides: CoupledDrum's one-way (the kinematic rotor, its
    contact impulses loading the FNCF body over the same step) at 50 and 200 pymunk iterations, and two-way, all on
    the E × 1e4 FNCF body. The two-way structure steps before the contacts it will carry (SPEC §13's staggering), so
    its quasi-static modes show the last step's impulses: the probe compared as recorded and one DEM step apart,
    over the settling (t ≤ ``settle``, the rotor at rest) and the whole run."""
    settings = DrumSettings(seed=0)
    every = int(round(1.0 / 60.0 / settings.dem_dt * 2))
    runs = _same_body_runs(t_end, settings.dem_dt, every, SAME_BODY_RUNS)
    (p1, x1), (p200, x200), (p2, x2) = runs["one-way", 50], runs["one-way", 200], runs["two-way", 50]
    n_settle = int(round(settle / settings.dem_dt))
    pos = lambda a: ", ".join(f"{1e3 * v:.4f}" for v in np.sqrt(np.mean(np.sum((a - x1) ** 2, axis=2), axis=1)))
    row = lambda p, lag: (relative_rms(p[lag:n_settle + lag], p1[:n_settle]), relative_rms(p[lag:], p1[:p1.shape[0] - lag]))
    (r0s, r0), (r1s, r1), (f0s, f0) = row(p2, 0), row(p2, 1), row(p200, 0)
    return (f"\nRigid limit on one FNCF body (E × 1e4, seed 0, {t_end:g} s; two-way against the coupled one-way at "
            f"50 pymunk iterations): probe relative RMS {r0:.2%} as recorded ({r0s:.2%} to t = {settle:g} s), "
            f"{r1:.2%} one DEM step apart ({r1s:.2%} to t = {settle:g} s); one-way at 200 iterations: {f0:.2%} "
            f"({f0s:.2%} to t = {settle:g} s). RMS sphere-position differences every {every} steps [mm]: two-way "
            f"{pos(x2)}; one-way at 200 iterations {pos(x200)}.\n")


def plot(results, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    for (seed, coupling), r in results.items():
        if seed != min(k[0] for k in results):
            continue
        axes[0].plot(r["t"], 1e3 * np.linalg.norm(r["probe"], axis=1), lw=0.7, label=coupling)
        axes[1].plot(r["t"], np.linalg.norm(r["force"], axis=1), lw=0.5, label=coupling)
        axes[2].plot(r["t"], r["torque"], lw=0.5, label=coupling)
    axes[0].set_ylabel("|probe deflection| [mm]")
    axes[1].set_ylabel("|contact force on rotor| [N]")
    axes[2].set_ylabel("drive torque [N m]")
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("rotor-drum seed 0: one-way replay vs two-way (proxy) coupling", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(run_tool(main, "drum_two_way.py"))
