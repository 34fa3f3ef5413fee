"""Runs of the multibody scenarios (SPEC §11): pendulum-flexible and slider-crank-flexible, with the FNCF core
or Exudyn's FFRF twin built from the same modes; ``result.npz`` (t, one ``sensor_<name>`` per sensor),
``summary.json``, a PNG of the main sensor and a rerun recording."""
import json
import time
from pathlib import Path

import numpy as np

from fncf_exu.errors import SettingsError

MULTIBODY_SCENARIOS = ("pendulum-flexible", "slider-crank-flexible")
MAIN_SENSOR = {"pendulum-flexible": "tip_deflection", "slider-crank-flexible": "mid_span_deflection"}
# what a scenario runs by default where the rotor's defaults do not fit (SPEC §11)
SCENARIO_DEFAULTS = {"slider-crank-flexible": {"t_end": 0.5},
                     "rotor-disc-3d": {"t_end": 0.01, "spectral_radius": 0.5},     # Exudyn's test (SPEC §14)
                     "sphere-impact": {"t_end": 0.2}}      # the first rebound, before the second impact


def _case(name):
    from fncf_exu import multibody_scenarios as ms
    if name == "pendulum-flexible":
        scenario = ms.PendulumFlexible()
        return scenario, scenario.beam, ms.pendulum_flexible_system
    scenario = ms.SliderCrankFlexible()
    return scenario, scenario.rod, ms.slider_crank_flexible_system


def run_multibody(options, out_dir=None):
    """Run a multibody scenario; returns (arrays, summary) and writes the outputs when ``out_dir`` is given."""
    from fncf_exu.app.run import check_output_dir, versions
    if options.solver not in ("fncf", "exudyn-ffrf"):
        raise SettingsError(f"{options.scenario} runs with --solver fncf or exudyn-ffrf, got {options.solver!r}")
    if out_dir is not None:
        check_output_dir(out_dir)
    scenario, beam, make = _case(options.scenario)
    model = beam.model()
    zeta, rayleigh = options.damping_ratio or 0.0, options.rayleigh
    if options.solver == "fncf":
        arrays, info, outline = _run_fncf(options, scenario, model, make, zeta, rayleigh)
    else:
        if zeta or rayleigh:
            raise SettingsError("the Exudyn FFRF twins of the multibody scenarios are undamped; drop --damping-ratio "
                                "/ --rayleigh or use --solver fncf")
        arrays, info, outline = _run_ffrf(options, scenario, model)
    main = arrays[f"sensor_{MAIN_SENSOR[options.scenario]}"]
    summary = {
        "scenario": options.scenario, "solver": options.solver, "dt_s": options.dt, "t_end_s": options.t_end,
        "spectral_radius": options.spectral_radius, "modes": int(model.n_modes), "steps": int(arrays["t"].size),
        "wall_time_s": float(info["wall_time_s"]), "max_constraint_residual": info.get("max_constraint_residual"),
        "newton_iterations": int(info.get("newton_iterations") or 0),
        f"{MAIN_SENSOR[options.scenario]}_max_m": float(np.max(np.linalg.norm(main, axis=1))),
        "mesh_nodes": int(model.n_nodes), "frequencies_hz_first": [float(f) for f in model.frequencies_hz[:3]],
        "damping_ratio": zeta, "units": {"dt_s": "s", "t_end_s": "s", "wall_time_s": "s",
                                         f"{MAIN_SENSOR[options.scenario]}_max_m": "m", "frequencies_hz_first": "Hz",
                                         "sensor_*": "SI (m, m/s, N, J)"},
        "versions": versions(),
    }
    if out_dir is None:
        return arrays, summary
    out = Path(out_dir)
    np.savez_compressed(out / "result.npz", **arrays)
    from fncf_exu.app.plots import plot_deflection
    quantity = MAIN_SENSOR[options.scenario].replace("_", " ")
    plot_deflection(arrays["t"], main, out / "deflection.png", quantity=quantity,
                    title=f"{options.scenario}: {quantity} ({options.solver}, dt {options.dt:g} s)")
    if options.rerun:
        from fncf_exu.app.recording import write_multibody_recording
        series = {k[len("sensor_"):]: v for k, v in arrays.items() if k.startswith("sensor_")}
        summary["recording_time_s"] = write_multibody_recording(out / "recording.rrd", arrays["t"], series, outline,
                                                                recording_id=f"{options.scenario}-{options.solver}")
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return arrays, summary


def _run_fncf(options, scenario, model, make, zeta, rayleigh):
    from fncf_exu.app.recording import boundary_loops
    from fncf_exu.items.sensors import SensorBodyCoordinates
    from fncf_exu.system import SolveDynamic, print_progress, time_step_settings
    mbs = make(model, scenario, form=options.form, dampingRatio=zeta,
               rayleighDamping=(0.0, 0.0) if rayleigh is None else tuple(rayleigh))
    body = 0                                              # the flexible body is the first object of both systems
    coords = mbs.AddSensor(SensorBodyCoordinates(body))
    settings = time_step_settings(options.dt, options.t_end)
    settings.timeIntegration.generalizedAlpha.spectralRadius = options.spectral_radius
    result = SolveDynamic(mbs, settings, progress=print_progress if options.progress else None)
    arrays = {"t": result.t[:result.completed]}
    for name, number in mbs.sensor_names.items():
        arrays[f"sensor_{name}"] = mbs.GetSensorStoredData(mbs.sensors[number])[:, 1:]
    info = dict(result.info, max_constraint_residual=float(np.nanmax(result.constraint_residual)))
    q = mbs.GetSensorStoredData(mbs.sensors[coords])[:, 1:]
    obj = mbs.objects[body]
    loops = boundary_loops(model.triangles)
    ring = np.concatenate(loops)
    B = obj.body.B.reshape(obj.body.n, obj.body.d, -1)[ring].reshape(ring.size * obj.body.d, -1)
    points = (q @ B.T).reshape(q.shape[0], ring.size, obj.body.d)[:, :, :2]
    return arrays, info, {"beam": (points, [len(loop) for loop in loops])}


def _run_ffrf(options, scenario, model):
    from fncf_exu.bridges import exudyn_multibody as em
    if options.scenario == "pendulum-flexible":
        out = em.run_pendulum_flexible_ffrf(model, scenario, options.dt, options.t_end,
                                            spectral_radius=options.spectral_radius)
        arrays = {"t": out["t"], "sensor_tip_deflection": out["tip_deflection"],
                  "sensor_tip_position": out["tip_position"],
                  "sensor_hinge_reaction": -out["hinge_reaction"],      # Exudyn's is the force on the ground
                  "sensor_energy": out["total_energy"][:, None]}
    else:
        out = em.run_slider_crank_flexible_ffrf(model, scenario, options.dt, options.t_end,
                                                spectral_radius=options.spectral_radius)
        arrays = {"t": out["t"], "sensor_mid_span_deflection": out["mid_span_deflection"],
                  "sensor_slider_position": np.column_stack([out["slider_x"], np.zeros_like(out["slider_x"])])}
    return arrays, out, None
