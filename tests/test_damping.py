"""Structural damping, the consistent (static) start and the smooth drive: physics checks (SPEC §12)."""
import json

import numpy as np
import pytest

import fncf_exu.system as fs
from fncf_exu.app.cli import main
from fncf_exu.app.run import relative_rms
from fncf_exu.bridges.exudyn import run_exudyn_ffrf, run_exudyn_fncf
from fncf_exu.errors import SettingsError
from fncf_exu.items.body_fncf import modal_damping
from fncf_exu.rotor.cases import rotor_cyclic_system
from fncf_exu.rotor.drive import RotorDrive
from fncf_exu.rotor.loads import NodalLoad
from fncf_exu.rotor.mesher import PROBE_NODE
from fncf_exu.solvers.basis import VariableBasis
from fncf_exu.items.ramp_drive import ConstantSpin  # noqa: E402

AT_REST = RotorDrive(t_start=10.0, t_full=11.0)     # never turns within these runs




def free_decay(model, delta0, dt, t_end, engine="numba", **damping):
    mbs = fs.MainSystem()
    mbs.AddObject(fs.ObjectFNCF(model, "compact", initialModalCoordinates=np.asarray(delta0, float), **damping))
    mbs.AddConstraint(fs.PinnedReference())
    mbs.AddConstraint(fs.PrescribedRotation(AT_REST))
    mbs.AddSensor(fs.SensorNodeDeflection(PROBE_NODE))
    mbs.Assemble()
    s = fs.time_step_settings(dt, t_end)
    s.engine = engine
    result = fs.SolveDynamic(mbs, s)
    return result.arrays()["t"], result.delta[:result.completed]


def damping_ratio_from_peaks(t, x):
    """ζ from the logarithmic decrement of the positive peaks (parabolic interpolation), fitted over all of them."""
    i = np.flatnonzero((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:]) & (x[1:-1] > 0)) + 1
    y0, y1, y2 = x[i - 1], x[i], x[i + 1]
    shift = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
    peaks = y1 - 0.25 * (y0 - y2) * shift
    times = t[i] + shift * (t[1] - t[0])
    slope, _ = np.polyfit(np.arange(peaks.size), np.log(peaks), 1)      # −Λ per period
    decrement = -slope
    return decrement / np.sqrt(4 * np.pi ** 2 + decrement ** 2), decrement, np.mean(np.diff(times))


def test_modal_damping_vector_and_bad_values():
    omega = np.array([100.0, 300.0])
    assert modal_damping(omega, [0.01, 0.02]).tolist() == [2.0, 12.0]
    assert np.allclose(modal_damping(omega, 0.0, 3.0, 1e-4), 3.0 + 1e-4 * omega ** 2, rtol=1e-15)
    with pytest.raises(SettingsError, match="-0.1"):
        modal_damping(omega, -0.1)
    with pytest.raises(SettingsError, match="one per mode"):
        modal_damping(omega, [0.1, 0.1, 0.1])
    with pytest.raises(SettingsError, match="beta.*nan"):
        modal_damping(omega, 0.0, 0.0, float("nan"))


@pytest.mark.parametrize("engine", ["numba", "numpy"])
def test_single_mode_decays_with_the_log_decrement_of_its_ratio(rotor10, engine):
    zeta = 0.02
    model = rotor10.truncated(1)
    dt = 1e-5                                       # 330 steps per period of mode 1 (305 Hz)
    t, delta = free_decay(model, [1e-4], dt, 0.04 if engine == "numba" else 0.012, engine, dampingRatio=zeta)
    measured, decrement, period = damping_ratio_from_peaks(t, delta[:, 0])
    assert decrement == pytest.approx(2 * np.pi * zeta / np.sqrt(1 - zeta ** 2), rel=1e-2)
    assert period == pytest.approx(2 * np.pi / (model.omega[0] * np.sqrt(1 - zeta ** 2)), rel=1e-3)


def test_rayleigh_damping_ratios_per_mode(rotor10):
    alpha, beta = 40.0, 1e-5
    model = rotor10.truncated(6)
    delta0 = 1e-5 * np.ones(6)                      # at rest the modal coordinates are uncoupled
    t, delta = free_decay(model, delta0, 5e-6, 0.02, rayleighDamping=(alpha, beta))
    expected = alpha / (2 * model.omega) + beta * model.omega / 2
    assert np.ptp(expected) > 0.5 * expected.min()   # the modes really have different ratios
    for k in range(6):
        measured, _, _ = damping_ratio_from_peaks(t, delta[:, k])
        assert measured == pytest.approx(expected[k], rel=1e-2), k


def test_exudyn_bodies_decay_like_fncf(rotor10):
    """The same modal D in Exudyn's FFRF body (dampingMatrixReduced) and in the FNCF body inside Exudyn."""
    model = rotor10.truncated(3)
    dt, t_end = 2e-5, 0.01
    delta0 = np.array([1e-4, -5e-5, 5e-5])
    mbs = fs.MainSystem()
    mbs.AddObject(fs.ObjectFNCF(model, "compact", initialModalCoordinates=delta0, dampingRatio=[0.02, 0.05, 0.01],
                                rayleighDamping=(0.0, 1e-6)))
    mbs.AddConstraint(fs.PinnedReference())
    mbs.AddConstraint(fs.PrescribedRotation(AT_REST))
    mbs.AddSensor(fs.SensorNodeDeflection(PROBE_NODE))
    mbs.Assemble()
    settings = fs.time_step_settings(dt, t_end)
    ours = fs.SolveDynamic(mbs, settings).arrays()["sensor_values"][:, 0]
    undamped = free_decay(model, delta0, dt, t_end)[1] @ model.Phi[2 * PROBE_NODE:2 * PROBE_NODE + 2].T
    ffrf = run_exudyn_ffrf(model, AT_REST, [], PROBE_NODE, dt, t_end, damping=mbs.objects[0].modal_damping(),
                           initial_modal_coordinates=delta0)["probe_deflection"]
    exu = run_exudyn_fncf(mbs, settings)["probe_deflection"]
    assert relative_rms(undamped, ours) > 0.05        # damping changes the answer …
    assert relative_rms(ffrf, ours) < 1e-8            # … in the same way in all three
    assert relative_rms(exu, ours) < 1e-10


@pytest.mark.parametrize("form", ["compact", "3d"])
def test_engines_agree_with_damping(rotor10, form):
    runs = {}
    for engine in ("numpy", "numba"):
        mbs = rotor_cyclic_system(rotor10, form, damping_ratio=0.05, rayleigh=(10.0, 1e-6))
        settings = fs.time_step_settings(1e-4, 0.25 if form == "compact" else 0.05)
        settings.engine = engine
        runs[engine] = fs.SolveDynamic(mbs, settings).arrays()["sensor_values"][:, 0]
    assert relative_rms(runs["numba"], runs["numpy"]) < 1e-10


def test_variable_basis_works_with_damping(rotor50):
    def make():
        mbs = rotor_cyclic_system(rotor50, "compact", damping_ratio=0.02)
        fs.SolveStatic(mbs, fs.time_step_settings(1e-4, 0.1))
        return mbs
    fixed = fs.SolveDynamic(make(), fs.time_step_settings(1e-4, 0.1)).arrays()
    result = fs.SolveDynamic(make(), fs.time_step_settings(1e-4, 0.1), basis=VariableBasis(50, threshold_rel=1e-3))
    variable = result.arrays()
    assert relative_rms(variable["sensor_values"][:, 0], fixed["sensor_values"][:, 0]) < 1e-2
    assert variable["n_active"].mean() < 25 and result.info["deactivations"] > 0
    assert np.max(variable["constraint_residual"]) < 1e-12


# ---- the static start -----------------------------------------------------------------------------
def _modal_load(model, loads, t):
    modes = model.mode_vectors()
    return sum(load.value(t) * np.einsum("mkc,kc->m", modes[:, load.nodes, :], load.weights[:, None] * load.direction)
               for load in loads)


@pytest.mark.parametrize("form", ["compact", "planar", "3d"])
def test_static_start_is_the_static_solution_of_the_t0_loads(rotor10, form):
    mbs = rotor_cyclic_system(rotor10, form, damping_ratio=0.02)
    static = fs.SolveStatic(mbs, fs.time_step_settings(1e-4, 0.01))
    expected = _modal_load(rotor10, mbs.load_list, 0.0) / rotor10.omega ** 2     # K δ = Φᵀ f(0), ω(0) = 0
    assert np.abs(static.delta[0] - expected).max() <= 1e-8 * np.abs(expected).max()
    probe = static.arrays()["sensor_values"][0, 0]
    assert np.linalg.norm(probe - rotor10.Phi[2 * PROBE_NODE:2 * PROBE_NODE + 2] @ expected) \
        <= 1e-8 * np.linalg.norm(probe)
    assert static.constraint_residual[0] < 1e-14
    assert np.array_equal(mbs.objects[0].initialModalCoordinates, static.delta[0])   # SolveDynamic starts here


def test_static_start_under_spin_is_the_centrifugal_deflection(rotor10):
    W = 500.0                                          # well below the first critical speed (≈ 1900 rad/s)
    mbs = rotor_cyclic_system(rotor10, "compact", drive=ConstantSpin(W), loads=[])
    static = fs.SolveStatic(mbs, fs.time_step_settings(1e-4, 0.01))
    X = rotor10.nodes.ravel()                          # node-major xy, as the mass matrix
    expected = W ** 2 * np.linalg.solve(np.diag(rotor10.omega ** 2) - W ** 2 * np.eye(10),
                                        rotor10.Phi.T @ (rotor10.mass @ X))     # SPEC §9 closed form
    assert np.abs(static.delta[0] - expected).max() <= 1e-8 * np.abs(expected).max()


@pytest.mark.parametrize("zeta", [0.0, 0.02])
def test_nothing_moves_from_the_static_start_under_constant_loads(rotor10, zeta):
    direction = np.array([np.cos(np.pi / 4 + np.pi / 2), np.sin(np.pi / 4 + np.pi / 2)])
    load = NodalLoad(np.array([PROBE_NODE]), np.ones(1), direction, lambda t: 10.0)
    mbs = rotor_cyclic_system(rotor10, "compact", drive=AT_REST, loads=[load], damping_ratio=zeta)
    settings = fs.time_step_settings(1e-4, 0.05)
    static = fs.SolveStatic(mbs, settings).delta[0]
    result = fs.SolveDynamic(mbs, settings)
    drift = np.abs(result.delta[:result.completed] - static).max()
    assert drift <= 1e-10 * np.abs(static).max()
    assert np.abs(result.delta[0] - static).max() <= 1e-8 * np.abs(static).max()     # the first step


def test_static_start_removes_the_start_up_ringing(rotor10):
    """From rest the t = 0 loads ring every mode; from the static start the response stays quasi-static."""
    t_end = 0.05                                       # before the spin-up
    deviation = {}
    for start in ("rest", "static"):
        mbs = rotor_cyclic_system(rotor10, "compact", damping_ratio=0.0)
        settings = fs.time_step_settings(1e-4, t_end)
        if start == "static":
            fs.SolveStatic(mbs, settings)
        result = fs.SolveDynamic(mbs, settings)
        quasi_static = np.array([_modal_load(rotor10, mbs.load_list, t) for t in result.t]) / rotor10.omega ** 2
        deviation[start] = np.abs(result.delta - quasi_static).max() / np.abs(quasi_static).max()
    assert deviation["rest"] > 0.5                     # a jump start: overshoot of the order of the static value
    assert deviation["static"] < 0.1 * deviation["rest"]


def test_static_start_needs_a_fixed_frame(rotor10):
    mbs = fs.MainSystem()
    mbs.AddObject(fs.ObjectFNCF(rotor10, "compact"))
    mbs.AddConstraint(fs.PinnedReference())
    mbs.Assemble()
    with pytest.raises(SettingsError, match="PrescribedRotation"):
        fs.SolveStatic(mbs)


# ---- the smooth drive ---------------------------------------------------------------------------
def test_smooth_drive_is_c2_and_reaches_the_same_angle():
    linear, smooth = RotorDrive(), RotorDrive(profile="smooth")
    h = 1e-6
    for t in (0.21, 0.25, 0.29):
        assert (smooth.angle(t + h) - smooth.angle(t - h)) / (2 * h) == pytest.approx(smooth.angular_velocity(t),
                                                                                     rel=1e-8)
        assert (smooth.angular_velocity(t + h) - smooth.angular_velocity(t - h)) / (2 * h) == \
            pytest.approx(smooth.angular_acceleration(t), rel=1e-6)
    for t in (0.2, 0.3):                               # θ̈ continuous (zero) at both ends; the linear ramp jumps
        assert abs(smooth.angular_acceleration(t - h) - smooth.angular_acceleration(t + h)) < 1e-3
        assert abs(linear.angular_acceleration(t - h) - linear.angular_acceleration(t + h)) > 100
    assert smooth.angle(0.3) == pytest.approx(linear.angle(0.3), rel=1e-14)
    assert smooth.angle(0.7) == pytest.approx(linear.angle(0.7), rel=1e-14)
    with pytest.raises(SettingsError, match="'cubic'"):
        RotorDrive(profile="cubic")


# ---- the command line ---------------------------------------------------------------------------
def test_cli_damping_ratio_zero_and_rest_reproduce_the_undamped_run_bitwise(tmp_path):
    from fncf_exu.rotor.model import rotor_modal_model
    out = tmp_path / "undamped"
    assert main(["run", "rotor-cyclic", "--modes", "10", "--t-end", "0.3", "--damping-ratio", "0", "--initial-state",
                 "rest", "--no-rerun", "--quiet", "--out", str(out)]) == 0
    model = rotor_modal_model(10)                      # the model the command line uses (same cache)
    direct = fs.SolveDynamic(rotor_cyclic_system(model, "compact"), fs.time_step_settings(1e-4, 0.3)).arrays()
    assert np.array_equal(np.load(out / "result.npz")["probe_deflection"], direct["sensor_values"][:, 0])


def test_cli_defaults_are_damped_and_static(tmp_path):
    runs = {}
    for name, extra in (("default", []), ("explicit", ["--damping-ratio", "0.02", "--initial-state", "static"]),
                        ("rayleigh", ["--rayleigh", "0", "1e-5"])):
        out = tmp_path / name
        assert main(["run", "rotor-cyclic", "--modes", "6", "--t-end", "0.02", "--no-rerun", "--quiet",
                     "--out", str(out)] + extra) == 0
        runs[name] = (np.load(out / "result.npz")["probe_deflection"], json.loads((out / "summary.json").read_text()))
    assert np.array_equal(runs["default"][0], runs["explicit"][0])
    assert runs["default"][1]["damping_ratio"] == 0.02 and runs["default"][1]["initial_state"] == "static"
    assert runs["rayleigh"][1]["damping_ratio"] == 0.0 and runs["rayleigh"][1]["rayleigh"] == [0.0, 1e-5]


@pytest.mark.parametrize("args, word", [(["--damping-ratio", "-0.1"], "-0.1"), (["--rayleigh", "1", "nan"], "nan")])
def test_cli_rejects_bad_damping(tmp_path, capsys, args, word):
    assert main(["run", "rotor-cyclic", "--modes", "4", "--t-end", "0.001", "--out", str(tmp_path)] + args) == 2
    assert word in capsys.readouterr().err


# ---- against Exudyn's FFRF body, damped and consistently started --------------------------------
def test_fncf_matches_exudyn_ffrf_with_damping_and_the_gap_shrinks_with_dt(rotor50):
    model = rotor50.truncated(10)
    t_end = 0.35                                        # rest, the spin-up and 50 ms at 100 rpm
    gaps = {}
    for dt in (2e-4, 1e-4):
        mbs = rotor_cyclic_system(model, "compact", damping_ratio=0.02)
        settings = fs.time_step_settings(dt, t_end)
        fs.SolveStatic(mbs, settings)
        ours = fs.SolveDynamic(mbs, settings).arrays()["sensor_values"][:, 0]
        obj = mbs.objects[0]
        ref = run_exudyn_ffrf(model, mbs.drive_function, mbs.load_list, PROBE_NODE, dt, t_end,
                              damping=obj.modal_damping(), initial_modal_coordinates=obj.initialModalCoordinates)
        gaps[dt] = relative_rms(ours, ref["probe_deflection"])
    assert gaps[1e-4] < 5e-3
    assert gaps[1e-4] < 0.5 * gaps[2e-4]               # second order: about a quarter


def test_quasi_static_velocities_start_a_ramped_load_without_ringing(rotor10):
    direction = np.array([np.cos(3 * np.pi / 4), np.sin(3 * np.pi / 4)])
    load = NodalLoad(np.array([PROBE_NODE]), np.ones(1), direction, lambda t: 10.0 + 2000.0 * t)
    deviation = {}
    for rate in (False, True):
        mbs = rotor_cyclic_system(rotor10, "compact", drive=AT_REST, loads=[load])
        settings = fs.time_step_settings(2e-5, 0.01)
        fs.SolveStatic(mbs, settings, quasiStaticVelocities=rate)
        result = fs.SolveDynamic(mbs, settings)
        quasi_static = np.array([_modal_load(rotor10, [load], t) for t in result.t]) / rotor10.omega ** 2
        deviation[rate] = np.abs(result.delta - quasi_static).max() / np.abs(quasi_static).max()
    assert deviation[False] > 1e-2                      # δ̇(0) = 0 under a ramp: free vibration of ~ḟ/(ω f)
    assert deviation[True] < 1e-2 * deviation[False]
