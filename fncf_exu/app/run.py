"""Run a scenario with one solver and write ``result.npz``, ``summary.json`` and plots to a folder."""
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from fncf_exu.solvers.basis import DEFAULT_DWELL_PERIODS, DEFAULT_HYSTERESIS, DEFAULT_THRESHOLD_REL
from fncf_exu.errors import LoadError, SettingsError, SolverDivergenceError

SOLVERS = ("fncf", "exudyn-fncf", "exudyn-ffrf")
SCENARIOS = ("rotor-cyclic", "rotor-drum", "rotor-spin")
SPIN_RAMP_S = 0.1     # rotor-spin: C² ramp from rest over this time, then constant


@dataclass
class RunOptions:
    scenario: str = "rotor-cyclic"
    solver: str = "fncf"
    form: str = "auto"
    modes: int = 50
    basis: str = "fixed"
    dt: float = 1e-4
    t_end: float = 1.0
    spectral_radius: float = 0.9
    threshold_abs: float = None
    threshold_rel: float = None
    energy: str = "modal"
    reactivation: str = "predictive"
    hysteresis: float = DEFAULT_HYSTERESIS
    dwell_periods: float = DEFAULT_DWELL_PERIODS
    reference: bool = True      # variable basis: also run the fixed basis, for the error and figure2
    rerun: bool = True
    exaggeration: float = 200.0
    scene_rate: float = 60.0
    dem_dt: float = 1e-4
    seed: int = 0
    checkpoint_every: float = 0.0   # seconds of simulated time; checkpoints go to DIR/checkpoint.npz
    progress: bool = True
    rpm: float = 1000.0             # rotor-spin: the final spin

    def validate(self):
        if self.scenario not in SCENARIOS:
            raise SettingsError(f"unknown scenario {self.scenario!r}; choose one of {', '.join(SCENARIOS)}")
        if self.solver not in SOLVERS:
            raise SettingsError(f"unknown solver {self.solver!r}; choose one of {', '.join(SOLVERS)}")
        if self.basis not in ("fixed", "variable"):
            raise SettingsError(f"unknown basis {self.basis!r}; choose 'fixed' or 'variable'")
        if self.scenario == "rotor-drum" and self.solver == "exudyn-fncf":
            raise SettingsError("rotor-drum runs with --solver fncf or exudyn-ffrf")
        if self.basis == "variable" and self.solver != "fncf":
            raise SettingsError(f"--basis variable needs --solver fncf, got {self.solver!r} (Exudyn's bodies keep "
                                f"a fixed basis)")
        if self.solver == "exudyn-ffrf" and self.form not in ("auto",):
            raise SettingsError(f"--form {self.form!r} does not apply to exudyn-ffrf (it has no FNCF form)")
        if not (np.isfinite(self.exaggeration) and self.exaggeration > 0):
            raise SettingsError(f"exaggeration must be finite and > 0, got {self.exaggeration!r}")
        if not (np.isfinite(self.scene_rate) and self.scene_rate > 0):
            raise SettingsError(f"scene_rate must be finite and > 0, got {self.scene_rate!r}")
        if self.scenario == "rotor-spin" and not (np.isfinite(self.rpm) and self.rpm >= 0):
            raise SettingsError(f"rpm must be finite and >= 0, got {self.rpm!r}")
        if self.scenario == "rotor-spin" and not self.t_end > SPIN_RAMP_S:
            raise SettingsError(f"rotor-spin needs t_end > the {SPIN_RAMP_S} s ramp, got {self.t_end!r}")
        self.make_basis()

    def make_basis(self):
        from fncf_exu.solvers.basis import FixedBasis, VariableBasis
        if self.basis == "fixed":
            return FixedBasis(self.modes)
        rel = self.threshold_rel if (self.threshold_rel is not None or self.threshold_abs is not None) else \
            DEFAULT_THRESHOLD_REL
        return VariableBasis(self.modes, threshold_abs=self.threshold_abs, threshold_rel=rel, energy=self.energy,
                             reactivation=self.reactivation, dwell_periods=self.dwell_periods,
                             hysteresis=self.hysteresis)


def _exaggeration(requested, deflection_max, paddle_radius=0.125):
    """The requested scale, capped so the largest deflection draws at most 10 % of the rotor radius."""
    if not deflection_max:
        return requested
    return float(min(requested, 0.1 * paddle_radius / deflection_max))


def load_options(out_dir):
    """The RunOptions a run in ``out_dir`` was started with."""
    path = Path(out_dir) / "options.json"
    if not path.exists():
        raise SettingsError(f"nothing to resume: {str(path)!r} does not exist")
    return RunOptions(**json.loads(path.read_text()))


def versions():
    import importlib.metadata as md
    out = {}
    for name in ("fncf-exu", "numpy", "scipy", "scikit-fem", "exudyn", "pymunk", "rerun-sdk", "matplotlib"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = None
    return out


def run(options, out_dir=None, resume=False):
    """Run one case; returns (arrays, summary). Writes outputs when ``out_dir`` is given.

    A solver failure still writes the steps completed before it, then re-raises. ``resume`` continues
    from ``out_dir/checkpoint.npz`` with the options saved in ``out_dir/options.json``.
    """
    from fncf_exu.rotor.model import rotor_modal_model
    from fncf_exu.rotor.mesher import PROBE_NODE

    if resume:
        options = load_options(out_dir)
    options.validate()
    if out_dir is not None:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        (Path(out_dir) / "options.json").write_text(json.dumps(asdict(options), indent=2))
    setup_start = time.perf_counter()
    model = rotor_modal_model(options.modes)
    setup_modes = time.perf_counter() - setup_start
    settings_start = time.perf_counter()
    from fncf_exu.rotor.cases import rotor_cyclic_system
    from fncf_exu.system import SolveDynamic, print_progress, time_step_settings

    settings = time_step_settings(options.dt, options.t_end)
    settings.timeIntegration.generalizedAlpha.spectralRadius = options.spectral_radius
    if options.checkpoint_every:
        if out_dir is None:
            raise SettingsError("checkpoints need an output folder")
        settings.checkpointEvery = options.checkpoint_every
        settings.checkpointFile = str(Path(out_dir) / "checkpoint.npz")
    checkpoint = Path(out_dir) / "checkpoint.npz" if resume else None
    if resume and not checkpoint.exists():
        raise SettingsError(f"nothing to resume: {str(checkpoint)!r} does not exist")
    progress = print_progress if options.progress else None
    history = scene = None
    if options.scenario == "rotor-drum" and resume:
        from fncf_exu.coupling.dem_loads import ContactHistory
        history, scene = ContactHistory.load(Path(out_dir) / "contact_force.npz"), []
    elif options.scenario == "rotor-drum":
        history, scene = _drum_history(options, progress)
        if out_dir is not None:
            history.save(Path(out_dir) / "contact_force.npz")
        from fncf_exu.rotor.cases import rotor_drum_system

        def make_system(form):
            return rotor_drum_system(model, history, form)
    elif options.scenario == "rotor-spin":
        from fncf_exu.rotor.drive import SmoothRotorDrive
        spin = SmoothRotorDrive(omega_max=options.rpm * 2 * np.pi / 60, t_start=0.0, t_full=SPIN_RAMP_S)

        def make_system(form):
            return rotor_cyclic_system(model, form, drive=spin, loads=[])
    else:
        def make_system(form):
            return rotor_cyclic_system(model, form)
    mbs = make_system(options.form)
    form = mbs.form if options.solver != "exudyn-ffrf" else "ffrf"
    error = None
    delta = angles = None
    basis_info = {}
    reference = None
    if options.solver == "fncf":
        setup_time = setup_modes + time.perf_counter() - settings_start
        try:
            result = SolveDynamic(mbs, settings, basis=options.make_basis(), progress=progress, resume=checkpoint)
        except (SolverDivergenceError, LoadError) as err:
            if getattr(err, "partial_result", None) is None:
                raise
            result, error = err.partial_result, err
        arrays = _fncf_arrays(result)
        info = result.info
        delta = result.delta[:result.completed]
        angles = np.array([mbs.drive_function.angle(t) for t in arrays["t"]])
        basis_info = {k: info.get(k) for k in ("reactivations", "deactivations", "discarded_energy", "discard_bound")}
        if options.basis == "variable" and options.reference and error is None:
            fixed = SolveDynamic(make_system(options.form), time_step_settings(options.dt, options.t_end))
            reference = _fncf_arrays(fixed)
            basis_info["reference_wall_time_s"] = fixed.info["wall_time_s"]
            basis_info["probe_error_vs_fixed"] = relative_rms(arrays["probe_deflection"], reference["probe_deflection"])
    elif options.solver == "exudyn-fncf":
        from fncf_exu.bridges.exudyn import run_exudyn_fncf
        out = run_exudyn_fncf(mbs, settings)
        setup_time = setup_modes + out["setup_time_s"]
        arrays, info = _exudyn_arrays(out, model), out
    else:
        from fncf_exu.bridges.exudyn import run_exudyn_ffrf
        if history is not None:
            from fncf_exu.coupling.dem_loads import replay_loads
            loads = replay_loads(history)
        else:
            loads = mbs.load_list
        out = run_exudyn_ffrf(model, mbs.drive_function, loads, PROBE_NODE, options.dt, options.t_end,
                              spectral_radius=options.spectral_radius)
        setup_time = setup_modes + out["setup_time_s"]
        arrays, info = _exudyn_arrays(out, model), out

    summary = {
        "scenario": options.scenario, "solver": options.solver, "form": form, "basis": options.basis,
        "modes": options.modes, "dt": options.dt, "t_end": options.t_end, "steps": int(arrays["t"].size),
        "mesh_nodes": int(model.n_nodes), "mesh_triangles": int(model.triangles.shape[0]),
        "wall_time_s": float(info["wall_time_s"]), "setup_time_s": float(setup_time),
        "newton_iterations": int(info.get("newton_iterations") or 0),
        "factorizations": int(info.get("factorizations") or 0),
        "max_constraint_residual": _nanmax(arrays["constraint_residual"]),
        "mean_active_modes": float(np.mean(arrays["n_active"])) if arrays["t"].size else 0.0,
        "probe_node": PROBE_NODE,
        "probe_deflection_max": float(np.max(np.linalg.norm(arrays["probe_deflection"], axis=1)))
        if arrays["t"].size else 0.0,
        "spectral_radius": options.spectral_radius,
        **basis_info,
        **({"threshold_abs": options.threshold_abs, "threshold_rel": options.make_basis().threshold_rel,
            "energy": options.energy, "reactivation": options.reactivation, "hysteresis": options.hysteresis,
            "dwell_periods": options.dwell_periods} if options.basis == "variable" else {}),
        "frequencies_hz_first": [float(f) for f in model.frequencies_hz[:3]],
        "completed": error is None,
        **(_drum_summary(history, info) if history is not None else {}),
        "versions": versions(),
    }
    if options.scenario == "rotor-spin":
        summary["rpm"] = options.rpm
        summary["steady_deflection_m"] = _steady_deflection(arrays, options.t_end)
    if error is not None:
        summary["error"] = str(error)
    exaggeration = _exaggeration(options.exaggeration, summary["probe_deflection_max"])
    summary["scene_exaggeration"] = exaggeration
    if out_dir is not None:
        write_outputs(out_dir, arrays, summary, reference)
        if options.rerun:
            from fncf_exu.app.recording import write_recording
            drum = None
            if history is not None and delta is not None:
                from fncf_exu.rotor.drum import DrumSettings
                ds = DrumSettings()
                drum = {"radius": ds.drum_radius, "sphere_radius": ds.sphere_radius,
                        "frames": [f for f in scene if f["step"] < delta.shape[0]]}
            seconds = write_recording(Path(out_dir) / "recording.rrd", {**arrays, "probe_node": PROBE_NODE}, model,
                                      delta, angles, exaggeration=exaggeration,
                                      scene_rate=options.scene_rate, recording_id=f"{options.scenario}-{options.solver}",
                                      drum=drum)
            summary["recording_time_s"] = seconds
            (Path(out_dir) / "summary.json").write_text(json.dumps(summary, indent=2))
    if out_dir is not None and history is not None and delta is not None and scene:
        from fncf_exu.rotor.drum import DrumSettings
        from fncf_exu.app.plots import plot_scene
        ds = DrumSettings()
        shown = [scene[0], min(scene, key=lambda f: abs(f["t"] - min(0.8, options.t_end)))]
        plot_scene(model, shown, delta, ds.drum_radius, ds.sphere_radius, Path(out_dir) / "scene.png",
                   exaggeration=exaggeration)
    if error is not None:
        raise error
    return arrays, summary


def _drum_history(options, progress):
    """Run the pymunk drum once on the structural grid (one-way coupling)."""
    from fncf_exu.rotor.drum import DrumDEM, DrumSettings
    from fncf_exu.coupling.dem_loads import contact_history
    from fncf_exu.rotor.mesher import rotor_mesh
    dem = DrumDEM(DrumSettings(dem_dt=options.dem_dt, seed=options.seed), contacts="rotor")
    frames = []
    history = contact_history(dem, rotor_mesh(), options.dt, options.t_end, progress=progress,
                              frame_rate=options.scene_rate, frames=frames)
    return history, frames


def _drum_summary(history, info):
    """Cost split: wall_time_s becomes the whole loop, DEM and coupling included."""
    structure = float(info["wall_time_s"])
    return {"dem_wall_time_s": history.dem_wall_time_s, "coupling_wall_time_s": history.coupling_wall_time_s,
            "structure_wall_time_s": structure, "mean_contacts": float(np.mean(history.n_contacts)),
            "dem_steps": history.dem_steps,
            "wall_time_s": structure + history.dem_wall_time_s + history.coupling_wall_time_s}


def _steady_deflection(arrays, t_end):
    """Body-frame probe deflection vector averaged over the last 10 % of the run (None if not reached)."""
    t = arrays["t"]
    last = t >= 0.9 * t_end
    if not t.size or t[-1] < t_end * (1 - 1e-9) or not last.any():
        return None
    return [float(x) for x in arrays["probe_deflection"][last].mean(axis=0)]


def _nanmax(x):
    x = np.asarray(x, dtype=float)
    return float(np.nanmax(x)) if x.size and np.any(np.isfinite(x)) else None


def _fncf_arrays(result):
    a = result.arrays()
    return {"t": a["t"], "probe_deflection": a["sensor_values"][:, 0, :], "n_active": a["n_active"],
            "active_modes": a["active_modes"], "mode_energy": a["mode_energy"],
            "flexible_energy": a["flexible_energy"], "constraint_residual": a["constraint_residual"]}


def _exudyn_arrays(out, model):
    n, m = out["t"].size, model.n_modes
    energy = out.get("mode_energy")
    if energy is None:
        energy = np.full((n, m), np.nan)
    return {"t": out["t"], "probe_deflection": out["probe_deflection"], "n_active": np.full(n, m),
            "active_modes": np.ones((n, m), dtype=bool), "mode_energy": energy,
            "flexible_energy": energy.sum(axis=1),
            "constraint_residual": out.get("constraint_residual", np.full(n, np.nan))}


def write_outputs(out_dir, arrays, summary, reference=None):
    from fncf_exu.app.plots import plot_deflection, plot_figure2
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out / "result.npz", **arrays)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    if arrays["t"].size:
        plot_deflection(arrays["t"], arrays["probe_deflection"], out / "deflection.png",
                        title=f"{summary['scenario']} · {summary['solver']} ({summary['form']}, "
                              f"{summary['modes']} modes) · node {summary['probe_node']}")
    if reference is not None:
        np.savez_compressed(out / "reference.npz", **reference)
        plot_figure2(reference, arrays, out / "figure2.png", probe_node=summary["probe_node"],
                     title=f"{summary['scenario']}, {summary['form']} form, {summary['modes']} modes, "
                           f"threshold_rel={summary.get('threshold_rel')}, error {summary['probe_error_vs_fixed']:.2%}")


def relative_rms(deflection, reference):
    """‖δ − δ_ref‖_rms / max‖δ_ref‖ over time (vector norm per sample), the comparison measure."""
    diff = np.linalg.norm(np.asarray(deflection) - np.asarray(reference), axis=1)
    return float(np.sqrt(np.mean(diff ** 2)) / np.max(np.linalg.norm(reference, axis=1)))
