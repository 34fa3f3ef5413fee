"""Runs of the coupled DEM scenes (SPEC §13): sphere-impact (rigid / one-way / two-way compared) and rotor-drum
with two-way coupling. Outputs: result.npz, summary.json (with ``energy_audit``), energy.png, and for the drum
scene.png (the deformed rotor the spheres met) and recording.rrd."""
import json
from pathlib import Path

import numpy as np

from fncf_exu.rotor.mesher import PROBE_NODE

COUPLINGS = ("rigid", "one-way", "two-way")
BOOKS_EVERY = 10        # rotor-drum: energy books recorded every 10 DEM steps at least (1 ms); they sum every step


def _model(options):
    from fncf_exu.app.run import parse_material
    from fncf_exu.rotor.model import rotor_modal_model
    return rotor_modal_model(options.modes, material=parse_material(options.material))


def run_sphere_impact(options, out_dir=None):
    """All three couplings (each < 1 s); ``options.coupling`` is the run whose books are ``energy_audit``."""
    from fncf_exu.rotor.impact import impact_measures, sphere_impact
    model = _model(options)
    zeta = options.damping()[0]
    main = options.coupling_mode()
    runs, series = {}, {}
    for coupling in COUPLINGS:
        drum, s, tip = sphere_impact(model, coupling, dem_dt=options.dem_dt, t_end=options.t_end, damping_ratio=zeta)
        impact_energy = drum.mass * drum.settings.gravity * 0.05
        books = drum.books.summary(impact_energy, "impact energy m g h")
        momentum = float(np.max(np.abs(s["structure_impulse"] + s["sphere_rotor_impulse"]))) if coupling != "rigid" \
            else 0.0
        runs[coupling] = {**impact_measures(s), "energy_audit": books,
                          "momentum_mismatch_max_n_s": momentum,
                          "sphere_impulse_peak_n_s": float(np.max(np.linalg.norm(s["sphere_rotor_impulse"], axis=1))),
                          "wall_time_s": sum(drum.wall_time[k] for k in ("dem", "coupling", "structure"))}
        series[coupling] = (drum, s)
    drum, s = series[main]
    summary = {"scenario": "sphere-impact", "coupling": main, "modes": options.modes, "dem_dt_s": options.dem_dt,
               "t_end_s": options.t_end, "damping_ratio": zeta, "tip_node": tip,
               "low_modes": int(np.sum(drum.structure.low)),
               "material": options.material, "energy_audit": runs[main]["energy_audit"], "comparison": runs,
               "proxy_scheme": "dynamic proxy body per contact, mobility of the modes with omega*dt <= 1 (SPEC §13)"}
    arrays = {"t": s["t"], "sphere_position": s["sphere_position"], "sphere_velocity": s["sphere_velocity"],
              "tip_deflection": s["tip_deflection"],
              **{f"books_{k}": v for k, v in drum.books.arrays().items()}}
    for c in COUPLINGS:
        arrays[f"{c}_sphere_y"] = series[c][1]["sphere_position"][:, 1]
        arrays[f"{c}_tip_deflection"] = series[c][1]["tip_deflection"]
    if out_dir is not None:
        out = Path(out_dir)
        np.savez_compressed(out / "result.npz", **arrays)
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
        from fncf_exu.app.plots import plot_energy, plot_impact
        plot_energy(drum.books.arrays(), out / "energy.png",
                    title=f"sphere-impact · {main} · residual {100 * summary['energy_audit']['residual_rel']:.2f} % "
                          f"of the impact energy")
        plot_impact({c: series[c][1] for c in COUPLINGS}, runs, out / "impact.png")
        if options.rerun:
            summary["recording_time_s"] = write_books_recording(out / "recording.rrd", drum.books.arrays(),
                                                                {"sphere/y": s["sphere_position"][:, 1],
                                                                 "tip/deflection_y": s["tip_deflection"][:, 1]},
                                                                s["t"], recording_id=f"sphere-impact-{main}")
            (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return arrays, summary


def write_books_recording(path, books, extra, t_extra, recording_id=None):
    """The energy books (and ``extra`` series on ``t_extra``) as rerun time series; returns the seconds spent."""
    import time
    import rerun as rr
    from fncf_exu.app.recording import TIMELINE
    start = time.perf_counter()
    rec = rr.RecordingStream("fncf-exu", recording_id=recording_id)
    rec.save(str(path))

    def series(entity, t, values):
        rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(t, float))],
                         columns=rr.Scalars.columns(scalars=np.asarray(values, float)))
    for k, v in books.items():
        if k != "t":
            series(f"energy_audit/{k}", books["t"], v)
    for k, v in extra.items():
        series(k, t_extra, v)
    rec.flush()
    return time.perf_counter() - start


def run_drum_two_way(options, out_dir=None, progress=None):
    """rotor-drum, two-way: (arrays, summary), with the energy audit and the deformed-rotor scene frames."""
    import time
    from fncf_exu.coupling.fncf_structure import FNCFStructure
    from fncf_exu.rotor.drum import DrumSettings, initial_sphere_positions
    from fncf_exu.rotor.mesher import RotorGeometry, rotor_mesh
    from fncf_exu.rotor.two_way import CoupledDrum
    from fncf_exu.coupling.dem_loads import substeps
    model = _model(options)
    settings = DrumSettings(dem_dt=options.dem_dt, seed=options.seed)
    geometry = RotorGeometry()
    every = substeps(options.dt, options.dem_dt)
    structure = FNCFStructure(model, options.make_drive(), options.dem_dt, options.damping()[0], t_end=options.t_end,
                              basis=options.make_basis if options.basis == "variable" else None)
    start = time.perf_counter()
    drum = CoupledDrum(settings, structure, rotor_mesh(geometry), geometry,
                       initial_sphere_positions(settings, geometry), options.coupling_mode(),
                       books_every=max(every, BOOKS_EVERY))
    setup = time.perf_counter() - start
    start = time.perf_counter()                   # wall_time_s: the loop (as pymunk alone's in tools/bench_drum.py)
    cpu_start = time.process_time()               # and its CPU time (a shared machine's other load left out)
    n_total = int(round(options.t_end / options.dem_dt))
    n_rec = n_total // every + 1
    # preallocated, filled by index: the records run at every DEM step (a list append per key cost ~5 µs of it)
    rec = {"t": np.zeros(n_rec), "delta": np.zeros((n_rec, structure.m)), "force": np.zeros((n_rec, 2)),
           "peak_force": np.zeros(n_rec), "drive_torque": np.zeros(n_rec), "n_active": np.zeros(n_rec, dtype=np.int64)}
    k_rec = [0]
    frames = []
    next_frame = [0.0]
    acc = [0.0, 0.0, 0.0, structure.drive_impulse]       # impulse x, y, peak force, drive impulse at the last record

    rec_t, rec_delta, rec_force, rec_peak, rec_torque, rec_active = (rec[k] for k in (
        "t", "delta", "force", "peak_force", "drive_torque", "n_active"))
    h = every * drum.dt

    def on_step(d):
        last = d.last
        jx, jy = last["impulse_sum"]
        acc[0] += jx
        acc[1] += jy
        acc[2] = max(acc[2], last["impulse_peak"] / d.dt)
        if d.n_steps % every:
            return
        k = k_rec[0]
        k_rec[0] = k + 1
        rec_t[k] = d.t
        rec_delta[k] = structure._q_now()        # (copied into the row: structure.q's own copy is not needed)
        rec_force[k, 0] = acc[0] / h
        rec_force[k, 1] = acc[1] / h
        rec_peak[k] = acc[2]
        drive = structure.drive_impulse
        rec_torque[k] = (drive - acc[3]) / h
        rec_active[k] = structure.active_modes.size
        acc[0] = acc[1] = acc[2] = 0.0
        acc[3] = drive
        if d.t >= next_frame[0] - 1e-12:
            pts, imp = last["points"], last["impulses"]
            frames.append({"t": d.t, "step": k, "spheres": d.sphere_states()[0].copy(),
                           "angle": structure.theta(), "points": pts.copy(), "forces": imp / d.dt if len(imp)
                           else np.zeros((0, 2))})
            next_frame[0] += 1.0 / options.scene_rate
        if progress and (d.n_steps // every) % max(1, n_total // every // 20) == 0:
            progress(d.n_steps // every, n_total // every, d.t, time.perf_counter() - start)

    drum.run(options.t_end, every=1, callback=on_step)
    wall = time.perf_counter() - start
    cpu = time.process_time() - cpu_start
    arrays = {k: v[:k_rec[0]] for k, v in rec.items()}
    arrays["probe_deflection"] = np.array([structure.node_deflection(PROBE_NODE, q) for q in arrays["delta"]])
    arrays["positions_end"] = drum.sphere_states()[0]
    arrays["frame_t"] = np.array([f["t"] for f in frames])
    arrays["frame_spheres"] = np.array([f["spheres"] for f in frames])
    drive_work = drum.books.summary()["drive_work_j"]
    audit = drum.books.summary(drive_work, "drive work")
    n = arrays["t"].size
    m = structure.m
    weight = drum.n * drum.mass * settings.gravity
    settle = arrays["t"] <= 0.2
    summary = {
        "scenario": "rotor-drum", "coupling": options.coupling_mode(),
        "structure": "the FNCF body, stepped with the DEM; unresolved modes (omega*dt > 1) quasi-static (SPEC §13)",
        "modes": options.modes, "low_modes": int(np.sum(structure.low)), "dt_s": options.dt, "dem_dt_s": options.dem_dt,
        "t_end_s": options.t_end, "steps": n, "seed": options.seed, "damping_ratio": options.damping()[0],
        "material": options.material, "drive": options.drive, "probe_node": PROBE_NODE,
        "probe_deflection_max_m": float(np.max(np.linalg.norm(arrays["probe_deflection"], axis=1))) if n else 0.0,
        "probe_deflection_rms_m": float(np.sqrt(np.mean(np.sum(arrays["probe_deflection"] ** 2, axis=1)))) if n else 0.0,
        "peak_contact_force_n": float(np.max(arrays["peak_force"])) if n else 0.0,
        "mean_drive_torque_nm": float(np.mean(arrays["drive_torque"][arrays["t"] > 0.3])) if np.any(arrays["t"] > 0.3)
        else None,
        "support_over_weight_settling": float(-np.mean(arrays["force"][settle, 1]) / weight) if np.any(settle) else None,
        "energy_audit": audit, "wall_time_s": wall, "loop_cpu_time_s": cpu, "setup_time_s": setup,
        "dem_wall_time_s": drum.wall_time["dem"], "coupling_wall_time_s": drum.wall_time["coupling"],
        "structure_wall_time_s": drum.wall_time["structure"], "proxy_bodies": len(drum.proxies),
        "coupling_split_s": {k: drum.wall_time[k] for k in ("proxies", "contacts", "books")},
        "books_every_steps": drum.books_every, "mean_placed_proxies": drum.proxy_steps / max(drum.n_steps, 1),
        "mean_active_modes": float(np.mean(arrays["n_active"])) if n else 0.0,   # of the integrated (low) modes
    }
    if out_dir is not None:
        out = Path(out_dir)
        books = drum.books.arrays()
        np.savez_compressed(out / "result.npz", **arrays, **{f"books_{k}": v for k, v in books.items()})
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
        from fncf_exu.app.plots import plot_deflection, plot_energy, plot_scene
        from fncf_exu.app.run import _exaggeration
        plot_deflection(arrays["t"], arrays["probe_deflection"], out / "deflection.png",
                        title=f"rotor-drum · two-way · {options.modes} modes · node {PROBE_NODE}", window=0.05,
                        window_label="last 50 ms")
        plot_energy(books, out / "energy.png", title=f"rotor-drum · {summary['coupling']} · seed {options.seed} · "
                    f"residual {100 * audit.get('residual_rel', 0):.2f} % of the drive work")
        exaggeration, note = _exaggeration(options.exaggeration, summary["probe_deflection_max_m"],
                                           geometry.paddle_radius)
        summary["scene_exaggeration"] = exaggeration
        if frames:
            shown = [frames[0], min(frames, key=lambda f: abs(f["t"] - min(0.8, options.t_end)))]
            plot_scene(model, shown, arrays["delta"], settings.drum_radius, settings.sphere_radius, out / "scene.png",
                       exaggeration=exaggeration, note=note,
                       title=f"rotor-drum · two-way · the deformed rotor the spheres met ({options.modes} modes)")
        if options.rerun:
            from fncf_exu.app.recording import write_recording
            energy = 0.5 * (model.omega ** 2) * arrays["delta"] ** 2
            rr_arrays = {"t": arrays["t"], "probe_deflection": arrays["probe_deflection"], "probe_node": PROBE_NODE,
                         "n_active": np.full(n, m), "active_modes": np.ones((n, m), bool), "mode_energy": energy,
                         "flexible_energy": energy.sum(axis=1), "constraint_residual": np.zeros(n)}
            angles = np.array([structure.theta(t) for t in arrays["t"]])
            seconds = write_recording(out / "recording.rrd", rr_arrays, model, arrays["delta"], angles,
                                      exaggeration=exaggeration, scene_rate=options.scene_rate,
                                      recording_id="rotor-drum-two-way",
                                      drum={"radius": settings.drum_radius, "sphere_radius": settings.sphere_radius,
                                            "frames": frames},
                                      extra_series={f"energy_audit/{k}": (books["t"], v) for k, v in books.items()
                                                    if k != "t"})
            summary["recording_time_s"] = seconds
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return arrays, summary
