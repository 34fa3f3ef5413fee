"""rotor-disc-3d: Exudyn's ``objectFFRFreducedOrderTest`` (SPEC §14) run with the FNCF body or with Exudyn's
``ObjectFFRFreducedOrder``; writes ``summary.json``, ``result.npz``, ``displacement.png`` and ``recording.rrd``.

Both solvers report on the Exudyn test's sensor grid (every 1e-4 s from t = 0, 101 rows), so their
``result.npz`` files compare row by row at any ``dt`` that divides 1e-4 s.
"""
import json
import time

import numpy as np

from fncf_exu.bridges import exudyn_rotor_disc as rd
from fncf_exu.errors import SettingsError

SCENARIO = "rotor-disc-3d"
SOLVERS = ("fncf", "exudyn-ffrf")
UNITS = {
    "dt_s": "s", "t_end_s": "s", "wall_time_s": "s (time stepping only)", "setup_time_s": "s",
    "recording_time_s": "s", "omega_z_end": "rad/s", "omega_z_start": "rad/s", "spectral_radius": "1",
    "test_result": "0.01 Σ|[t, ux, uy, uz]| of node 110, s and m mixed as in Exudyn's test",
    "exudyn_reference_test_result": "Exudyn's runTestSuiteRefSol.py value (dt 1e-4, ρ∞ 0.5)",
    "max_constraint_residual": "max |C(q)| over the body's rows (orthonormality: 1; γ − δ⊗ρ: modal units)",
    "displacement_max_m": "m", "frequencies_hz": "Hz", "scene_exaggeration": "1",
}


def _sampled(t, values, initial, t_end):
    """Rows of the test's sensor grid (t = 0, 1e-4, …): the run's values, ``initial`` at t = 0."""
    from fncf_exu.multibody_rotor_disc import exudyn_test_data
    rows = exudyn_test_data(np.asarray(t), np.asarray(values), t_end=t_end)
    rows[0, 1:] = initial
    return rows


def _run_fncf(fem, dt, t_end, spectral_radius):
    import fncf_exu.system as fs
    from fncf_exu.fem.modal import ModalModel
    from fncf_exu.multibody_rotor_disc import rotor_disc_system

    start = time.perf_counter()
    model = ModalModel.FromFEMinterface(fem)
    mbs, model = rotor_disc_system(model, fem)
    mbs.Assemble()
    settings = fs.time_step_settings(dt, t_end)
    settings.timeIntegration.generalizedAlpha.spectralRadius = spectral_radius
    setup = time.perf_counter() - start
    result = fs.SolveDynamic(mbs, settings)
    arrays = result.arrays()
    obj, lay, idx = mbs.object_of(0), mbs.object_of(0).layout(), mbs.coordinate_index(0)
    q0 = mbs.initial_q_full()
    rec = result.records()
    missing = np.setdiff1d(idx[np.concatenate([lay.t, lay.rho])], result.q_index)
    if missing.size:      # the sensors record the frame; without it the scene cannot be drawn
        raise SettingsError(f"frame coordinates {missing.tolist()} are not recorded by the sensors")
    t_all = np.concatenate([[0.0], rec.t])
    q_t = np.vstack([q0[idx[lay.t]], rec.q[:, idx[lay.t]]])
    rho = np.vstack([q0[idx[lay.rho]], rec.q[:, idx[lay.rho]]])
    delta = np.vstack([q0[idx[lay.delta]], rec.delta])
    displacement = _sampled(rec.t, arrays["sensor_displacement"], 0.0, t_end)
    omega0 = np.array([0.0, 0.0, obj.initialAngularVelocity]) if np.ndim(obj.initialAngularVelocity) == 0 \
        else np.asarray(obj.initialAngularVelocity, dtype=float)
    omega = _sampled(rec.t, arrays["sensor_angular_velocity"], omega0, t_end)
    rows = np.searchsorted(t_all, displacement[:, 0] - 1e-12)
    info = result.info
    return model, {
        "sensor": displacement, "angular_velocity": omega,
        "frame_position": q_t[rows], "frame_rotation": rho[rows].reshape(-1, 3, 3).transpose(0, 2, 1),
        "delta": delta[rows], "wall_time_s": info["wall_time_s"], "setup_time_s": setup,
        "newton_iterations": int(info["newton_iterations"]), "steps": int(info["steps"]),
        "max_constraint_residual": float(np.nanmax(arrays["constraint_residual"])),
    }


def _run_ffrf(fem, dt, t_end, spectral_radius):
    from fncf_exu.fem.modal import ModalModel

    start = time.perf_counter()
    model = ModalModel.FromFEMinterface(fem)
    setup = time.perf_counter() - start
    r = rd.run_exudyn_rotor_disc(dt=dt, t_end=t_end, spectral_radius=spectral_radius, fem=fem, motion=True)
    # Exudyn's modal coordinates in the FEMinterface basis Ψ, projected onto the model's Φ (same subspace)
    Psi = np.asarray(fem.modeBasis["matrix"], dtype=float)
    to_model = model.Phi.T @ (model.mass @ Psi)
    return model, {
        "sensor": r["sensor"], "angular_velocity": r["angular_velocity"],
        "frame_position": r["frame_position"], "frame_rotation": r["frame_rotation"],
        "delta": r["modal_coordinates"] @ to_model.T, "wall_time_s": r["wall_time_s"], "setup_time_s": setup,
        "newton_iterations": r["newton_iterations"], "steps": r["steps"],
    }


def plot_sensor_displacement(t, displacement, path, title):
    """Node-110 global displacement (mm) against time (ms); returns the path."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for k, label in enumerate(("u_x", "u_y", "u_z")):
        ax.plot(1e3 * np.asarray(t), 1e3 * np.asarray(displacement)[:, k], label=label)
    ax.set_xlabel("t [ms]")
    ax.set_ylabel("displacement of node 110 [mm]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def run_rotor_disc(solver="fncf", dt=rd.STEP, spectral_radius=rd.SPECTRAL_RADIUS, out_dir="out/rotor-disc-3d",
                   rerun=True, t_end=rd.END_TIME, exaggeration=None, fem=None):
    """Run the rotor disc with ``solver`` (fncf | exudyn-ffrf) and write its outputs to ``out_dir``.

    Returns (arrays, summary): arrays = {'t' (101,), 'sensor_displacement' (101, 3) [m] global displacement
    of node 110, 'sensor_angular_velocity' (101, 3) [rad/s] of the body frame}, the Exudyn test's grid;
    summary as written to ``summary.json``. ``out_dir`` None writes nothing. ``fem``: the test's
    FEMinterface (:func:`~fncf_exu.bridges.exudyn_rotor_disc.rotor_disc_fem`, read-only here), to reuse it.
    """
    from fncf_exu.app.run import check_output_dir, versions
    if solver not in SOLVERS:
        raise SettingsError(f"solver must be one of {', '.join(SOLVERS)}, got {solver!r}")
    rd.check_settings(dt, t_end, spectral_radius)
    if exaggeration is not None and not (np.isfinite(exaggeration) and exaggeration > 0):
        raise SettingsError(f"exaggeration must be finite and > 0, got {exaggeration!r}")
    out = check_output_dir(out_dir) if out_dir is not None else None
    fem = rd.rotor_disc_fem()[0] if fem is None else fem
    model, r = (_run_fncf if solver == "fncf" else _run_ffrf)(fem, dt, t_end, spectral_radius)
    data = r["sensor"]
    arrays = {"t": data[:, 0].copy(), "sensor_displacement": data[:, 1:].copy(),
              "sensor_angular_velocity": np.asarray(r["angular_velocity"])[:, 1:].copy()}
    summary = {
        "scenario": SCENARIO, "solver": solver, "dt_s": dt, "t_end_s": t_end, "spectral_radius": spectral_radius,
        "test_result": rd.test_result_of(data),
        "exudyn_reference_test_result": rd.EXUDYN_REFERENCE_TEST_RESULT,
        "omega_z_start": float(arrays["sensor_angular_velocity"][0, 2]),
        "omega_z_end": float(arrays["sensor_angular_velocity"][-1, 2]),
        "displacement_max_m": float(np.abs(arrays["sensor_displacement"]).max()),
        "wall_time_s": r["wall_time_s"], "setup_time_s": r["setup_time_s"],
        "newton_iterations": r["newton_iterations"], "steps": r["steps"],
        "n_modes": model.n_modes, "frequencies_hz": model.frequencies_hz.tolist(),
    }
    if "max_constraint_residual" in r:
        summary["max_constraint_residual"] = r["max_constraint_residual"]
    if out is None:
        return arrays, summary
    np.savez_compressed(out / "result.npz", **arrays)
    plot_sensor_displacement(arrays["t"], arrays["sensor_displacement"], out / "displacement.png",
                             f"rotor-disc-3d, {solver}, dt {dt:g} s, ρ∞ {spectral_radius:g}: "
                             f"test_result {summary['test_result']:.10g}")
    if rerun:
        from fncf_exu.app.recording import write_recording_3d
        series = {"sensor/displacement": (arrays["t"], arrays["sensor_displacement"]),
                  "sensor/angular_velocity": (arrays["t"], arrays["sensor_angular_velocity"])}
        seconds, scale = write_recording_3d(out / "recording.rrd", model, arrays["t"], r["frame_position"],
                                            r["frame_rotation"], r["delta"], series, exaggeration=exaggeration,
                                            application_id="fncf-exu", recording_id=f"{SCENARIO}-{solver}")
        summary["recording_time_s"] = seconds
        summary["scene_exaggeration"] = scale
    summary["units"] = {k: v for k, v in UNITS.items() if k in summary}
    summary["versions"] = versions()
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return arrays, summary
