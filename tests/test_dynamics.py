"""Index-3 generalized-α on the FNCF rotor: physics checks against independent references."""
import numpy as np
import pytest

import fncf_exu.system as fs
from fncf_exu.rotor.cases import rotor_cyclic_system
from fncf_exu.errors import LoadError, SettingsError, SolverDivergenceError
from fncf_exu.rotor.loads import NodalLoad
from fncf_exu.rotor.drive import RotorDrive
from fncf_exu.rotor.mesher import PROBE_NODE
from fncf_exu.app.run import relative_rms

AT_REST = RotorDrive(t_start=10.0, t_full=11.0)     # never turns within these runs


def solve(mbs, dt, t_end, **settings):
    s = fs.time_step_settings(dt, t_end)
    for key, value in settings.items():
        setattr(s.timeIntegration.generalizedAlpha if key == "spectralRadius" else s.timeIntegration.newton,
                key, value)
    return fs.SolveDynamic(mbs, s).arrays()


def probe(arrays):
    return arrays["sensor_values"][:, 0, :]


@pytest.fixture(scope="module")
def cyclic_forms(rotor10):
    """rotor-cyclic through the spin-up, 10 modes, in each form."""
    return {form: solve(rotor_cyclic_system(rotor10, form), 1e-4, 0.35) for form in ("compact", "planar", "3d")}


def test_forms_agree_to_round_off(cyclic_forms):
    ref = probe(cyclic_forms["compact"])
    assert np.max(np.linalg.norm(ref, axis=1)) > 1e-5          # the loads do deflect the paddle
    for form in ("planar", "3d"):
        assert relative_rms(probe(cyclic_forms[form]), ref) < 1e-7, form


def test_constraints_hold_every_step(cyclic_forms):
    for form, arrays in cyclic_forms.items():
        assert np.max(arrays["constraint_residual"]) < 1e-10, form


def test_quasi_static_deflection_matches_modal_static_solution(rotor50):
    """A slowly ramped load on a body at rest settles at Φ Ω⁻² Φᵀ f.

    The pin and the drive react on the frame coordinates only, so the modal static response is
    exact for any load here (SPEC §1 quotes this quantity).
    """
    ramp = 0.05                                                  # 15 periods of the first mode
    nodes = np.array([PROBE_NODE])
    direction = np.array([-1.0, 1.0]) / np.sqrt(2)               # normal to the 45° paddle
    load = NodalLoad(nodes, [1.0], direction,
                     lambda t: 10.0 * (0.5 * (1 - np.cos(np.pi * min(t, ramp) / ramp))))
    mbs = rotor_cyclic_system(rotor50, "compact", drive=AT_REST, loads=[load])
    arrays = solve(mbs, 1e-4, 0.08)
    f = np.zeros(2 * rotor50.n_nodes)
    f[2 * PROBE_NODE:2 * PROBE_NODE + 2] = 10.0 * direction
    static = (rotor50.Phi @ ((rotor50.Phi.T @ f) / rotor50.omega ** 2))[2 * PROBE_NODE:2 * PROBE_NODE + 2]
    settled = probe(arrays)[-200:].mean(axis=0)
    assert np.linalg.norm(settled - static) < 2e-3 * np.linalg.norm(static)
    assert 1.5e-4 < np.linalg.norm(static) < 5e-4               # SPEC §1: about 0.28 mm


@pytest.mark.parametrize("mode", [0, 3])
def test_free_vibration_at_the_modal_frequency(rotor10, mode):
    dt = 2e-5
    period = 2 * np.pi / rotor10.omega[mode]
    mbs = fs.MainSystem()
    delta0 = np.zeros(10)
    delta0[mode] = 1e-4
    mbs.AddObject(fs.ObjectFNCF(rotor10, "compact", initialModalCoordinates=delta0))
    mbs.AddConstraint(fs.PinnedReference())
    mbs.AddConstraint(fs.PrescribedRotation(AT_REST))
    mbs.AddSensor(fs.SensorNodeDeflection(PROBE_NODE))
    mbs.Assemble()
    s = fs.time_step_settings(dt, round(20 * period / dt) * dt)
    s.timeIntegration.generalizedAlpha.spectralRadius = 1.0
    arrays = fs.SolveDynamic(mbs, s).arrays()
    x = probe(arrays)[:, np.argmax(np.abs(rotor10.Phi[2 * PROBE_NODE:2 * PROBE_NODE + 2, mode]))]
    t = arrays["t"]
    up = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    t_up = t[up] - x[up] * dt / (x[up + 1] - x[up])
    measured = np.mean(np.diff(t_up))
    # ρ∞ = 1 is the trapezoidal rule on a linear oscillator: ω_h = (2/h) arctan(ω h / 2)
    discrete_period = 2 * np.pi / (2 / dt * np.arctan(rotor10.omega[mode] * dt / 2))
    assert measured == pytest.approx(discrete_period, rel=2e-5)
    assert measured == pytest.approx(period, rel=1e-3)
    energy = arrays["flexible_energy"]
    assert np.ptp(energy) < 1e-3 * energy[0]                     # ρ∞ = 1 conserves energy


def test_second_order_convergence(rotor50):
    """Error against a dt/8 reference shrinks at order 2 ± 0.3 (SPEC §5), through a spin-up.

    Order 2 shows once every kept mode is resolved. The loads switch on at t = 0 and excite
    undamped free vibration of every mode, so at dt = 4e-4…1e-4 with 10 or 50 modes (ω h up to
    ~10²) the error is not yet asymptotic; 4 modes (≤ 831 Hz, ω h ≤ 0.26) are.
    """
    model = rotor50.truncated(4)
    drive = RotorDrive(t_start=0.005, t_full=0.015)
    t_end, steps = 0.03, (5e-5, 2.5e-5, 1.25e-5)
    ref_dt = steps[-1] / 8
    runs = {dt: probe(solve(rotor_cyclic_system(model, "compact", drive=drive), dt, t_end)) for dt in steps + (ref_dt,)}
    errors = []
    for dt in steps:
        stride = int(round(dt / ref_dt))
        errors.append(relative_rms(runs[dt], runs[ref_dt][stride - 1::stride]))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - 2.0) <= 0.3), (errors, orders)


# ---- bad input ------------------------------------------------------------------------------
@pytest.mark.parametrize("dt, t_end, match", [(0.0, 1.0, "dt must be finite and > 0, got 0.0"),
                                              (np.nan, 1.0, "got nan"),
                                              (-1e-4, 1.0, "got -0.0001"),
                                              (3e-4, 0.001, "not a whole number of steps dt=0.0003"),
                                              (1e-4, -1.0, "t_end must be finite and > 0.0, got -1.0")])
def test_bad_time_steps(dt, t_end, match):
    with pytest.raises(SettingsError, match=match):
        fs.time_step_settings(dt, t_end)


def test_bad_spectral_radius(rotor10):
    mbs = rotor_cyclic_system(rotor10, "compact")
    s = fs.time_step_settings(1e-4, 0.001)
    s.timeIntegration.generalizedAlpha.spectralRadius = 1.5
    with pytest.raises(SettingsError, match="spectralRadius must lie in \\[0, 1\\], got 1.5"):
        fs.SolveDynamic(mbs, s)


def test_nan_load_stops_with_a_typed_error_and_keeps_earlier_steps(rotor10):
    load = NodalLoad([PROBE_NODE], [1.0], [0.0, 1.0], lambda t: np.nan if t > 0.0049 else 1.0)
    mbs = rotor_cyclic_system(rotor10, "compact", drive=AT_REST, loads=[load])
    s = fs.time_step_settings(1e-4, 0.01)
    with pytest.raises(LoadError, match=r"load on nodes \[430\] is not finite at t=0.005: nan") as info:
        fs.SolveDynamic(mbs, s)
    assert info.value.partial_result.completed == 49


def test_newton_failure_names_step_time_and_norms_and_keeps_results(rotor10):
    mbs = rotor_cyclic_system(rotor10, "compact")
    s = fs.time_step_settings(1e-4, 0.3)
    s.timeIntegration.newton.maxIterations = 1                   # one iteration cannot converge
    with pytest.raises(SolverDivergenceError, match=r"at step 1, t=0.0001 s: \|residual\|=") as info:
        fs.SolveDynamic(mbs, s)
    err = info.value
    assert err.step == 1 and err.time == pytest.approx(1e-4) and err.residual_norms
    assert err.partial_result.completed == 0


def test_newton_failure_mid_run_keeps_completed_steps(rotor10):
    """A violent spin-up at t = 5 ms with a 3-iteration cap: the steps before it survive."""
    drive = RotorDrive(omega_max=1e4, t_start=0.005, t_full=0.0051)
    mbs = rotor_cyclic_system(rotor10, "compact", drive=drive)
    s = fs.time_step_settings(1e-4, 0.01)
    s.timeIntegration.newton.maxIterations = 3
    with pytest.raises(SolverDivergenceError) as info:
        fs.SolveDynamic(mbs, s)
    err = info.value
    partial = err.partial_result
    assert err.step > 50 and partial.completed == err.step - 1
    arrays = partial.arrays()
    assert np.all(np.isfinite(arrays["sensor_values"])) and np.max(arrays["constraint_residual"]) < 1e-10


def test_sensor_and_load_nodes_are_checked(rotor10):
    mbs = fs.MainSystem()
    mbs.AddObject(fs.ObjectFNCF(rotor10))
    with pytest.raises(SettingsError, match="sensor node 5000 is not in the mesh"):
        mbs.AddSensor(fs.SensorNodeDeflection(5000))
    with pytest.raises(LoadError, match="node 848"):
        mbs.AddLoad(fs.LoadBodyNodal(NodalLoad([848], [1.0], [1.0, 0.0], lambda t: 1.0)))
