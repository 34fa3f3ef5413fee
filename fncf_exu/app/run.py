"""Run a scenario with one solver and write ``result.npz``, ``summary.json`` and plots to a folder."""
import json
import os
import time
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np

from fncf_exu.solvers.basis import DEFAULT_DWELL_PERIODS, DEFAULT_HYSTERESIS, DEFAULT_THRESHOLD_REL
from fncf_exu.errors import LoadError, MaterialError, SettingsError, SolverDivergenceError

SOLVERS = ("fncf", "exudyn-fncf", "exudyn-ffrf")
ROTOR_SCENARIOS = ("rotor-cyclic", "rotor-drum", "rotor-spin")
SPIN_RAMP_S = 0.1     # rotor-spin: C² ramp from rest over this time, then constant
SCENARIOS = ROTOR_SCENARIOS + ("pendulum-flexible", "slider-crank-flexible", "rotor-disc-3d", "sphere-impact")
COUPLINGS = ("rigid", "one-way", "two-way")
DEFAULT_COUPLING = {"rotor-drum": "two-way", "sphere-impact": "two-way"}
# Named materials (plane stress, SI: E [Pa], nu, rho [kg/m³], thickness [m]); polyamide is SPEC §1's rotor.
MATERIALS = {"polyamide": (2.5e9, 0.39, 1140.0, 0.020), "steel": (210e9, 0.30, 7850.0, 0.020),
             "aluminium": (70e9, 0.33, 2700.0, 0.020)}
SCENE_FRACTION = 0.1        # the largest deflection draws at most this fraction of the body radius
AUTO_EXAGGERATION = 200.0   # upper bound of the automatic scene scale


def parse_material(spec):
    """A :class:`~fncf_exu.fem.modal.Material` from a preset name or ``"E,nu,rho,thickness"`` (SI units)."""
    from fncf_exu.fem.modal import Material
    if isinstance(spec, Material):
        return spec
    text = str(spec).strip()
    if text.lower() in MATERIALS:
        return Material(*MATERIALS[text.lower()])
    parts = text.split(",")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = None
    if values is None or len(values) != 4:
        raise MaterialError(f"material {text!r} is neither a preset ({', '.join(MATERIALS)}) nor "
                            f"'E,nu,rho,thickness' in Pa, -, kg/m^3, m")
    return Material(*values)


INITIAL_STATES = ("static", "rest")


def _variable(o):
    return o.basis == "variable"


def _rotor(o):
    return o.scenario in ROTOR_SCENARIOS


def _drum(o):
    return o.scenario == "rotor-drum"


def _draws_scene(o):
    return o.rerun or o.scenario == "rotor-drum"


# Options that act only on some runs: field -> (does it act on these options?, where it applies). An option
# given where it does nothing is rejected, naming it. A new option joins with one line.
APPLIES = {
    "threshold_abs": (_variable, "--basis variable"),
    "threshold_rel": (_variable, "--basis variable"),
    "energy": (_variable, "--basis variable"),
    "reactivation": (_variable, "--basis variable"),
    "hysteresis": (_variable, "--basis variable"),
    "dwell_periods": (_variable, "--basis variable"),
    "reference": (_variable, "--basis variable"),
    "dem_dt": (lambda o: o.scenario in ("rotor-drum", "sphere-impact"), "rotor-drum and sphere-impact"),
    "coupling": (lambda o: o.scenario in ("rotor-drum", "sphere-impact"), "rotor-drum and sphere-impact"),
    "seed": (_drum, "rotor-drum"),
    "exaggeration": (_draws_scene, "runs that draw a scene (a recording, or rotor-drum's scene.png)"),
    "scene_rate": (_draws_scene, "runs that draw a scene (a recording, or rotor-drum's scene.png)"),
    "checkpoint_every": (lambda o: o.solver == "fncf" and _rotor(o), "--solver fncf on the rotor scenarios"),
    "modes": (lambda o: _rotor(o) or o.scenario == "sphere-impact",
              "the rotor scenarios and sphere-impact (the multibody ones fix their modes, SPEC §11)"),
    "basis": (_rotor, "the rotor scenarios"),
    "material": (lambda o: _rotor(o) or o.scenario == "sphere-impact", "the rotor scenarios and sphere-impact"),
    "initial_state": (_rotor, "the rotor scenarios"),
    "drive": (lambda o: o.scenario in ("rotor-cyclic", "rotor-drum"), "rotor-cyclic and rotor-drum"),
    "rpm": (lambda o: o.scenario == "rotor-spin", "rotor-spin"),
}
FLAGS = {"reference": "--no-reference", "rerun": "--no-rerun", "progress": "--quiet"}


def flag(name):
    """The command-line spelling of a RunOptions field."""
    return FLAGS.get(name, "--" + name.replace("_", "-"))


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
    exaggeration: float = None  # scene deformation scale; None: automatic (SCENE_FRACTION, at most 200)
    scene_rate: float = 60.0
    dem_dt: float = 1e-4
    seed: int = 0
    checkpoint_every: float = 0.0   # seconds of simulated time; checkpoints go to DIR/checkpoint.npz
    progress: bool = True
    material: str = "polyamide"     # a MATERIALS name or "E,nu,rho,thickness" (SI)
    damping_ratio: float = None     # modal ζ; None: DEFAULT_DAMPING_RATIO, or 0 when rayleigh is given
    rayleigh: tuple = None          # (α, β): α + β ω_k² on the modal coordinates
    initial_state: str = "static"   # static: equilibrium of the t = 0 loads (SolveStatic); rest: δ = 0
    drive: str = "linear"           # ω ramp profile: linear or smooth (C²)
    rpm: float = 1000.0             # rotor-spin: the final spin [rpm]
    coupling: str = None            # rotor-drum / sphere-impact: rigid, one-way or two-way (None: DEFAULT_COUPLING)

    def damping(self):
        """(ζ, (α, β) or None) of the run."""
        from fncf_exu.rotor.cases import DEFAULT_DAMPING_RATIO
        zeta = self.damping_ratio
        if zeta is None:
            zeta = DEFAULT_DAMPING_RATIO if self.rayleigh is None else 0.0
        return zeta, None if self.rayleigh is None else tuple(float(x) for x in self.rayleigh)

    def coupling_mode(self):
        """The run's DEM coupling: ``coupling``, else the scenario's DEFAULT_COUPLING (None for the others)."""
        return self.coupling or DEFAULT_COUPLING.get(self.scenario)

    def make_drive(self):
        from fncf_exu.rotor.drive import RotorDrive
        return RotorDrive(profile=self.drive)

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
        if self.exaggeration is not None and not (np.isfinite(self.exaggeration) and self.exaggeration > 0):
            raise SettingsError(f"exaggeration must be finite and > 0, got {self.exaggeration!r}")
        if not (np.isfinite(self.scene_rate) and self.scene_rate > 0):
            raise SettingsError(f"scene_rate must be finite and > 0, got {self.scene_rate!r}")
        if self.coupling is not None and self.coupling not in COUPLINGS:
            raise SettingsError(f"unknown coupling {self.coupling!r}; choose one of {', '.join(COUPLINGS)}")
        if self.scenario == "rotor-drum" and self.coupling_mode() == "rigid":
            raise SettingsError("rotor-drum runs with --coupling one-way or two-way (rigid: sphere-impact)")
        if self.scenario == "rotor-drum" and self.coupling_mode() == "two-way" and (
                self.solver != "fncf" or self.checkpoint_every):
            bad = f"--solver {self.solver}" if self.solver != "fncf" else f"--checkpoint-every {self.checkpoint_every}"
            raise SettingsError(f"{bad} does not work with --coupling two-way (the default for rotor-drum), which "
                                f"steps the FNCF body with the DEM; add --coupling one-way (the replay) for it")
        inert = inert_options(self)
        if inert:
            raise SettingsError(inert_message(inert))
        parse_material(self.material)
        if self.initial_state not in INITIAL_STATES:
            raise SettingsError(f"unknown initial state {self.initial_state!r}; choose one of "
                                f"{', '.join(INITIAL_STATES)}")
        if self.rayleigh is not None and len(self.rayleigh) != 2:
            raise SettingsError(f"rayleigh takes two values (alpha, beta), got {self.rayleigh!r}")
        from fncf_exu.items.body_fncf import modal_damping
        zeta, rayleigh = self.damping()
        modal_damping(np.ones(1), zeta, *(rayleigh or (0.0, 0.0)))
        self.make_drive()
        if self.scenario == "rotor-spin" and not (np.isfinite(self.rpm) and self.rpm >= 0):
            raise SettingsError(f"rpm must be finite and >= 0, got {self.rpm!r}")
        if self.scenario == "rotor-spin" and not self.t_end > SPIN_RAMP_S:
            raise SettingsError(f"rotor-spin needs t_end > the {SPIN_RAMP_S} s ramp, got {self.t_end!r}")
        self.make_basis()

    def make_basis(self, modes=None):
        """The run's basis over ``modes`` modes (default: --modes)."""
        from fncf_exu.solvers.basis import FixedBasis, VariableBasis
        modes = self.modes if modes is None else modes
        if self.basis == "fixed":
            return FixedBasis(modes)
        rel = self.threshold_rel if (self.threshold_rel is not None or self.threshold_abs is not None) else \
            DEFAULT_THRESHOLD_REL
        return VariableBasis(modes, threshold_abs=self.threshold_abs, threshold_rel=rel, energy=self.energy,
                             reactivation=self.reactivation, dwell_periods=self.dwell_periods,
                             hysteresis=self.hysteresis)


_DEFAULTS = {f.name: f.default for f in fields(RunOptions)}


def inert_options(options, given=None):
    """[(field, where it applies)] of the options in ``given`` (default: those not at their default value)
    that do nothing in this run."""
    names = [n for n in APPLIES if getattr(options, n) != _DEFAULTS[n]] if given is None else \
        [n for n in given if n in APPLIES]
    return [(n, APPLIES[n][1]) for n in names if not APPLIES[n][0](options)]


def inert_message(inert):
    return "; ".join(f"{flag(n)} does nothing here: it applies only to {where}" for n, where in inert)


def reference_options(options):
    """The fixed-basis reference of a variable-basis run: the same options with the basis changed to fixed
    (options that then do nothing back at their defaults, no checkpoints, no outputs of its own)."""
    ref = replace(options, basis="fixed", checkpoint_every=0.0, rerun=False)
    return replace(ref, **{n: _DEFAULTS[n] for n, _ in inert_options(ref)})


def check_output_dir(path):
    """Create ``path`` if needed and check a file can be written in it, before any computing."""
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
        probe = p / f".fncf-exu-write-check-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise SettingsError(f"cannot write to the output folder {str(p)!r}: {exc.strerror or exc}") from None
    return p


def _exaggeration(requested, deflection_max, radius=0.125):
    """(scale, note): the requested scale (default automatic, at most 200), capped so the largest deflection
    draws at most SCENE_FRACTION of the body radius; ``note`` says so when a requested scale was capped."""
    cap = SCENE_FRACTION * radius / deflection_max if deflection_max else np.inf
    if requested is None:
        return float(min(AUTO_EXAGGERATION, cap)), None
    if requested <= cap:
        return float(requested), None
    return float(cap), (f"--exaggeration {requested:g} reduced to {cap:.3g}: the largest deflection "
                        f"({1e3 * deflection_max:.3g} mm) draws at {SCENE_FRACTION:.0%} of the body radius")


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


def simulation_settings(options, checkpoint_file=None):
    """The solver settings of a run: every option that shapes the time integration goes through here, so a
    reference run built from the same options integrates the same way."""
    from fncf_exu.system import time_step_settings
    settings = time_step_settings(options.dt, options.t_end)
    settings.timeIntegration.generalizedAlpha.spectralRadius = options.spectral_radius
    if options.checkpoint_every:
        if checkpoint_file is None:
            raise SettingsError("checkpoints need an output folder")
        settings.checkpointEvery = options.checkpoint_every
        settings.checkpointFile = str(checkpoint_file)
    return settings


def make_system(options, model, history=None, settings=None):
    """The mbs of a run's scenario, built from its options (and, for rotor-drum, its contact history),
    started from the static equilibrium of its t = 0 loads when ``initial_state`` is static."""
    from fncf_exu.rotor.cases import rotor_cyclic_system, rotor_drum_system
    from fncf_exu.system import SolveStatic
    zeta, rayleigh = options.damping()
    body = dict(drive=options.make_drive(), damping_ratio=zeta, rayleigh=rayleigh)
    if options.scenario == "rotor-drum":
        mbs = rotor_drum_system(model, history, options.form, **body)
    elif options.scenario == "rotor-spin":
        from fncf_exu.rotor.drive import SmoothRotorDrive
        body["drive"] = SmoothRotorDrive(omega_max=options.rpm * 2 * np.pi / 60, t_start=0.0, t_full=SPIN_RAMP_S)
        mbs = rotor_cyclic_system(model, options.form, loads=[], **body)
    else:
        mbs = rotor_cyclic_system(model, options.form, **body)
    if options.initial_state == "static":
        SolveStatic(mbs, settings if settings is not None else simulation_settings(options))
    return mbs


# units of the summary's numbers ("1": dimensionless); names with a unit suffix say it themselves
SUMMARY_UNITS = {
    "dt_s": "s", "t_end_s": "s", "wall_time_s": "s", "setup_time_s": "s", "reference_wall_time_s": "s",
    "dem_wall_time_s": "s", "coupling_wall_time_s": "s", "structure_wall_time_s": "s", "recording_time_s": "s",
    "probe_deflection_max_m": "m", "frequencies_hz_first": "Hz", "discarded_energy_j": "J",
    "discard_bound_j": "J", "threshold_abs_j": "J", "threshold_rel": "1 (fraction of the flexible energy)",
    "probe_error_vs_fixed": "1 (relative RMS: |δ − δ_fixed|_rms / max|δ_fixed|)",
    "max_constraint_residual": "max |C(q)| (pin rows in m, frame rows dimensionless)",
    "mean_active_modes": "1", "mean_contacts": "1", "spectral_radius": "1", "hysteresis": "1",
    "dwell_periods": "periods of each mode", "scene_exaggeration": "1 (deformation scale in the scene)",
    "material": "E [Pa], nu [1], rho [kg/m^3], thickness [m]",
    "damping_ratio": "1 (modal ζ)", "rayleigh": "α [1/s], β [s]", "rpm": "rev/min",
    "steady_deflection_m": "m (body frame, x and y)",
}


def run(options, out_dir=None, resume=False):
    if options.scenario not in ROTOR_SCENARIOS:
        options.validate()
        if resume:
            raise SettingsError(f"--resume applies to the rotor scenarios, not {options.scenario}")
        if options.scenario == "sphere-impact":
            from fncf_exu.app.coupled_run import run_sphere_impact
            if out_dir is not None:
                check_output_dir(out_dir)
            return run_sphere_impact(options, out_dir)
        if options.scenario == "rotor-disc-3d":
            from fncf_exu.app.rotor_disc_run import run_rotor_disc
            if out_dir is not None:
                check_output_dir(out_dir)
            return run_rotor_disc(options.solver, options.dt, options.spectral_radius, out_dir,
                                  rerun=options.rerun, t_end=options.t_end)
        from fncf_exu.app.multibody_run import run_multibody
        return run_multibody(options, out_dir)
    return _run_rotor(options, out_dir, resume)


def _run_rotor(options, out_dir=None, resume=False):
    """Run one case; returns (arrays, summary). Writes outputs when ``out_dir`` is given.

    A solver failure still writes the steps completed before it, then re-raises. ``resume`` continues
    from ``out_dir/checkpoint.npz`` with the options saved in ``out_dir/options.json``.
    """
    from fncf_exu.rotor.model import rotor_modal_model
    from fncf_exu.rotor.mesher import PROBE_NODE

    if resume:
        if out_dir is None:
            raise SettingsError("resume needs the output folder of the run to continue")
        options = replace(load_options(out_dir), progress=options.progress)
    options.validate()
    if out_dir is not None:
        check_output_dir(out_dir)
    if options.scenario == "rotor-drum" and options.coupling_mode() == "two-way" and not resume:
        from fncf_exu.app.coupled_run import run_drum_two_way
        from fncf_exu.system import print_progress
        if out_dir is not None:
            (Path(out_dir) / "options.json").write_text(json.dumps(asdict(options), indent=2))
        return run_drum_two_way(options, out_dir, print_progress if options.progress else None)
    checkpoint = Path(out_dir) / "checkpoint.npz" if resume else None
    if resume and not checkpoint.exists():
        raise SettingsError(f"nothing to resume: {str(checkpoint)!r} does not exist")
    if out_dir is not None and not resume:
        (Path(out_dir) / "options.json").write_text(json.dumps(asdict(options), indent=2))
    material = parse_material(options.material)
    setup_start = time.perf_counter()
    model = rotor_modal_model(options.modes, material=material)
    setup_modes = time.perf_counter() - setup_start
    settings_start = time.perf_counter()
    from fncf_exu.system import SolveDynamic, print_progress

    settings = simulation_settings(options, Path(out_dir) / "checkpoint.npz" if out_dir is not None else None)
    progress = print_progress if options.progress else None
    history = scene = dem_times = None
    if options.scenario == "rotor-drum":
        history, scene, dem_times = _drum_inputs(options, out_dir, resume, progress)
    mbs = make_system(options, model, history, settings)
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
        basis_info = {"reactivations": info.get("reactivations"), "deactivations": info.get("deactivations"),
                      "discarded_energy_j": info.get("discarded_energy"),
                      "discard_bound_j": info.get("discard_bound")}
        if options.basis == "variable" and options.reference and error is None:
            ref_options = reference_options(options)
            fixed = SolveDynamic(make_system(ref_options, model, history), simulation_settings(ref_options),
                                 basis=ref_options.make_basis())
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
        if out.get("modal_coordinates") is not None:     # the same Φ: the scene draws as for fncf
            delta, angles = out["modal_coordinates"], out["rotation_angle"]

    summary = {
        "scenario": options.scenario, "solver": options.solver, "form": form, "basis": options.basis,
        "modes": options.modes, "dt_s": options.dt, "t_end_s": options.t_end, "steps": int(arrays["t"].size),
        "mesh_nodes": int(model.n_nodes), "mesh_triangles": int(model.triangles.shape[0]),
        "material": {"name": options.material, "E": material.E, "nu": material.nu, "rho": material.rho,
                     "thickness": material.thickness},
        "wall_time_s": float(info["wall_time_s"]), "setup_time_s": float(setup_time),
        "newton_iterations": int(info.get("newton_iterations") or 0),
        "factorizations": int(info.get("factorizations") or 0),
        "max_constraint_residual": _nanmax(arrays["constraint_residual"]),
        "mean_active_modes": float(np.mean(arrays["n_active"])) if arrays["t"].size else 0.0,
        "probe_node": PROBE_NODE,
        "probe_deflection_max_m": float(np.max(np.linalg.norm(arrays["probe_deflection"], axis=1)))
        if arrays["t"].size else 0.0,
        "spectral_radius": options.spectral_radius,
        "damping_ratio": options.damping()[0], "rayleigh": options.damping()[1],
        "initial_state": options.initial_state, "drive": options.drive,
        **basis_info,
        **({"threshold_abs_j": options.threshold_abs, "threshold_rel": options.make_basis().threshold_rel,
            "energy": options.energy, "reactivation": options.reactivation, "hysteresis": options.hysteresis,
            "dwell_periods": options.dwell_periods} if options.basis == "variable" else {}),
        "frequencies_hz_first": [float(f) for f in model.frequencies_hz[:3]],
        "completed": error is None,
        **(_drum_summary(dem_times, history, info) if history is not None else {}),
        "versions": versions(),
    }
    if options.scenario == "rotor-spin":
        summary["rpm"] = options.rpm
        summary["steady_deflection_m"] = _steady_deflection(arrays, options.t_end)
    if error is not None:
        summary["error"] = str(error)
    from fncf_exu.rotor.mesher import RotorGeometry
    exaggeration, note = _exaggeration(options.exaggeration, summary["probe_deflection_max_m"],
                                       RotorGeometry().paddle_radius)
    summary["scene_exaggeration"] = exaggeration
    if note:
        summary["scene_exaggeration_note"] = note
    if out_dir is not None:
        summary["units"] = {k: v for k, v in SUMMARY_UNITS.items() if k in summary or k == "recording_time_s"}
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
        shown = [f for f in scene if f["step"] < delta.shape[0]]
        if shown:
            shown = [shown[0], min(shown, key=lambda f: abs(f["t"] - min(0.8, options.t_end)))]
            plot_scene(model, shown, delta, ds.drum_radius, ds.sphere_radius, Path(out_dir) / "scene.png",
                       exaggeration=exaggeration, note=note,
                       title=f"rotor-drum · {options.solver} ({form}, {options.modes} modes, {options.basis} basis)")
    if error is not None:
        raise error
    return arrays, summary


def _drum_inputs(options, out_dir, resume, progress):
    """(contact history, scene frames, DEM timings) of rotor-drum: run pymunk once on the structural grid
    (one-way coupling) and keep it in ``out_dir``, or, on resume, read it back from there."""
    from fncf_exu.coupling.dem_loads import ContactHistory
    if resume:
        history = ContactHistory.load(Path(out_dir) / "contact_force.npz")
        frames, times = load_frames(Path(out_dir) / "dem_frames.npz")
        return history, frames, times
    history, frames = _drum_history(options, progress)
    times = {"dem_wall_time_s": history.dem_wall_time_s, "coupling_wall_time_s": history.coupling_wall_time_s,
             "dem_steps": history.dem_steps}
    if out_dir is not None:
        history.save(Path(out_dir) / "contact_force.npz")
        save_frames(Path(out_dir) / "dem_frames.npz", frames, times)
    return history, frames, times


def _drum_history(options, progress):
    """Run the pymunk drum once on the structural grid (one-way coupling): (history, scene frames)."""
    from fncf_exu.rotor.drum import DrumDEM, DrumSettings
    from fncf_exu.coupling.dem_loads import contact_history
    from fncf_exu.rotor.mesher import rotor_mesh
    dem = DrumDEM(DrumSettings(dem_dt=options.dem_dt, seed=options.seed), contacts="rotor")
    frames = []
    history = contact_history(dem, rotor_mesh(), options.dt, options.t_end, progress=progress,
                              frame_rate=options.scene_rate, frames=frames)
    return history, frames


def save_frames(path, frames, times):
    """The DEM scene snapshots (ragged contact lists stored flat, with offsets) and the DEM timings."""
    counts = np.array([len(f["points"]) for f in frames], dtype=np.int64)
    flat = (lambda key: np.concatenate([f[key] for f in frames]) if frames else np.zeros((0, 2)))
    np.savez_compressed(path, t=np.array([f["t"] for f in frames]), step=np.array([f["step"] for f in frames]),
                        angle=np.array([f["angle"] for f in frames]),
                        spheres=np.array([f["spheres"] for f in frames]), counts=counts,
                        points=flat("points").reshape(-1, 2), forces=flat("forces").reshape(-1, 2),
                        times=json.dumps(times))


def load_frames(path):
    if not Path(path).exists():
        raise SettingsError(f"cannot resume rotor-drum: {str(path)!r} (its DEM scene) does not exist")
    d = np.load(path)
    edges = np.concatenate([[0], np.cumsum(d["counts"])])
    frames = [{"t": float(d["t"][i]), "step": int(d["step"][i]), "angle": float(d["angle"][i]),
               "spheres": d["spheres"][i], "points": d["points"][edges[i]:edges[i + 1]],
               "forces": d["forces"][edges[i]:edges[i + 1]]} for i in range(d["t"].size)]
    return frames, json.loads(str(d["times"]))


def _drum_summary(times, history, info):
    """Cost split: wall_time_s becomes the whole loop, DEM and coupling included."""
    structure = float(info["wall_time_s"])
    return {"dem_wall_time_s": times["dem_wall_time_s"], "coupling_wall_time_s": times["coupling_wall_time_s"],
            "structure_wall_time_s": structure, "mean_contacts": float(np.mean(history.n_contacts)),
            "dem_steps": times["dem_steps"],
            "wall_time_s": structure + times["dem_wall_time_s"] + times["coupling_wall_time_s"]}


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


def deflection_title(summary):
    basis = summary["basis"] + " basis"
    if summary["basis"] == "variable":
        basis += f", {summary['mean_active_modes']:.1f} of {summary['modes']} modes active on average"
    else:
        basis += f", {summary['modes']} modes"
    return (f"{summary['scenario']} · {summary['solver']} ({summary['form']}) · {basis} · "
            f"dt {summary['dt_s']:g} s, ρ∞ {summary['spectral_radius']:g} · node {summary['probe_node']}")


def figure2_title(summary):
    return (f"{summary['scenario']}, {summary['form']} form, {summary['modes']} modes, "
            f"threshold_rel={summary.get('threshold_rel')}, ρ∞ {summary.get('spectral_radius')}, "
            f"error vs fixed {summary['probe_error_vs_fixed']:.2%}")


# one load period of the cyclic paddle forces (20 Hz); rotor-drum has none, its inset shows the last 50 ms
LOAD_PERIOD_S = {"rotor-cyclic": 1.0 / 20.0}


def write_outputs(out_dir, arrays, summary, reference=None):
    from fncf_exu.app.plots import plot_deflection, plot_figure2
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out / "result.npz", **arrays)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    if arrays["t"].size:
        period = LOAD_PERIOD_S.get(summary["scenario"])
        plot_deflection(arrays["t"], arrays["probe_deflection"], out / "deflection.png",
                        title=deflection_title(summary), window=period or 0.05,
                        window_label="one load period" if period else "last 50 ms")
    if reference is not None:
        np.savez_compressed(out / "reference.npz", **reference)
        plot_figure2(reference, arrays, out / "figure2.png", probe_node=summary["probe_node"],
                     title=figure2_title(summary))


def relative_rms(deflection, reference):
    """‖δ − δ_ref‖_rms / max‖δ_ref‖ over time (vector norm per sample), the comparison measure."""
    diff = np.linalg.norm(np.asarray(deflection) - np.asarray(reference), axis=1)
    return float(np.sqrt(np.mean(diff ** 2)) / np.max(np.linalg.norm(reference, axis=1)))
