"""The variable modal basis: exact deactivation, reduced systems, reactivation, energy bookkeeping."""
import numpy as np
import pytest

import fncf_exu.system as fs
from fncf_exu.solvers.basis import VariableBasis
from fncf_exu.rotor.cases import rotor_cyclic_system
from fncf_exu.errors import SettingsError
from fncf_exu.rotor.loads import NodalLoad
from fncf_exu.rotor.drive import RotorDrive
from fncf_exu.rotor.mesher import PROBE_NODE
from fncf_exu.app.run import relative_rms

AT_REST = RotorDrive(t_start=10.0, t_full=11.0)


def run(mbs, dt, t_end, basis=None, engine="numba"):
    settings = fs.time_step_settings(dt, t_end)
    settings.engine = engine
    return fs.SolveDynamic(mbs, settings, basis=basis)


@pytest.fixture(scope="module")
def cyclic(rotor50):
    """rotor-cyclic through the spin-up: fixed 50 modes and the default variable basis."""
    fixed = run(rotor_cyclic_system(rotor50, "compact"), 1e-4, 0.35)
    variable = run(rotor_cyclic_system(rotor50, "compact"), 1e-4, 0.35, VariableBasis(50, threshold_rel=1e-3))
    return fixed, variable


def test_variable_basis_tracks_the_fixed_basis_with_few_modes(cyclic):
    fixed, variable = cyclic
    a, b = fixed.arrays(), variable.arrays()
    assert relative_rms(b["sensor_values"][:, 0], a["sensor_values"][:, 0]) < 0.01
    assert b["n_active"].mean() < 0.25 * 50
    assert np.max(b["constraint_residual"]) < 1e-10


def test_inactive_modes_are_exactly_zero(cyclic):
    _, variable = cyclic
    k = variable.completed
    inactive = ~variable.active_modes[:k]
    assert inactive.any()
    assert np.all(variable.delta[:k][inactive] == 0.0) and np.all(variable.delta_dot[:k][inactive] == 0.0)


def test_factorisation_cache_is_bounded_and_reused(cyclic):
    _, variable = cyclic
    info = variable.info
    assert info["factorization_cache_size"] <= fs.SimulationSettings().factorizationCacheSize
    # a set change inside the compiled loop updates the previous set's inverse (low rank) instead of a fresh one,
    # or returns to a set it met before and takes that set's inverses again
    assert info["set_changes"] > 10
    assert info["set_returns"] > 0
    assert info["set_inverse_updates"] + info["set_returns"] >= 0.9 * info["set_changes"]


@pytest.mark.parametrize("form, size", [("compact", lambda m: (4 + 3 * m, 1 + 2 * m)),
                                        ("planar", lambda m: (6 + 5 * m, 3 + 4 * m)),
                                        ("3d", lambda m: (12 + 10 * m, 6 + 9 * m))])
def test_reduced_system_sizes(rotor10, form, size):
    mbs = rotor_cyclic_system(rotor10, form)
    problem = mbs.problem([1, 4, 7])
    assert (problem.lay.nq, problem.lay.nc) == size(3)
    full = mbs.problem(None)
    # the reduced mass matrix is an index selection of the full one
    idx = problem.unknown_index[:problem.lay.nq]
    assert np.array_equal(problem.mass, full.mass[np.ix_(idx, idx)])


def test_every_form_runs_the_variable_basis_to_the_same_motion(rotor10):
    runs = {form: run(rotor_cyclic_system(rotor10, form), 1e-4, 0.05, VariableBasis(10, threshold_rel=1e-3)).arrays()
            for form in ("compact", "planar", "3d")}
    ref = runs["compact"]
    for form in ("planar", "3d"):
        assert np.array_equal(runs[form]["active_modes"], ref["active_modes"]), form
        assert relative_rms(runs[form]["sensor_values"][:, 0], ref["sensor_values"][:, 0]) < 1e-7, form


@pytest.mark.parametrize("rule", ["predictive", "seed"])
def test_compiled_loop_and_numpy_reference_make_the_same_decisions(rotor10, rule):
    out = {}
    for engine in ("numpy", "numba"):
        basis = VariableBasis(10, threshold_rel=1e-3, reactivation=rule)
        out[engine] = run(rotor_cyclic_system(rotor10, "compact"), 1e-4, 0.32, basis, engine)
    a, b = out["numpy"].arrays(), out["numba"].arrays()
    assert np.array_equal(a["active_modes"], b["active_modes"])
    assert relative_rms(b["sensor_values"][:, 0], a["sensor_values"][:, 0]) < 1e-8
    assert out["numpy"].info["reactivations"] == out["numba"].info["reactivations"]


def test_a_load_brings_a_dropped_mode_back(rotor50):
    """Quiet for 20 ms (every mode is dropped), then a smooth load on the probe node: the modes it
    excites come back, and their response matches the fixed basis."""
    t_on, ramp = 0.02, 0.01
    load = NodalLoad([PROBE_NODE], [1.0], np.array([-1.0, 1.0]) / np.sqrt(2),
                     lambda t: 0.0 if t < t_on else 5.0 * (0.5 - 0.5 * np.cos(np.pi * min((t - t_on) / ramp, 1.0))))
    make = lambda: rotor_cyclic_system(rotor50, "compact", drive=AT_REST, loads=[load])
    fixed = run(make(), 1e-4, 0.05)
    basis = VariableBasis(50, threshold_abs=1e-12, hysteresis=10)
    variable = run(make(), 1e-4, 0.05, basis)
    before = variable.active_modes[int(t_on / 1e-4) - 5]
    assert before.sum() == 0                                       # the quiet phase dropped every mode
    f = rotor50.Phi[2 * PROBE_NODE:2 * PROBE_NODE + 2].T @ (np.array([-1.0, 1.0]) / np.sqrt(2))
    mode = int(np.argmax(f ** 2 / rotor50.omega ** 2))             # the mode this load excites most
    assert variable.active_modes[-1, mode] and basis.reactivations >= 1
    after = slice(int(t_on / 1e-4), None)
    err = relative_rms(variable.delta[after, mode:mode + 1].repeat(2, 1), fixed.delta[after, mode:mode + 1].repeat(2, 1))
    assert err < 0.02
    assert relative_rms(variable.arrays()["sensor_values"][after, 0], fixed.arrays()["sensor_values"][after, 0]) < 0.02


def test_the_seed_rule_waits_for_the_first_load(rotor50):
    """The seed rule does not see loads: while nothing moves it keeps every mode (an empty set's energy would never
    rise again: the one-way drum before its first contact kept 0.02 modes on average and missed every blow), and
    once the load acts it drops to the modes that carry the response."""
    t_on, ramp = 0.02, 0.01
    load = NodalLoad([PROBE_NODE], [1.0], np.array([-1.0, 1.0]) / np.sqrt(2),
                     lambda t: 0.0 if t < t_on else 5.0 * (0.5 - 0.5 * np.cos(np.pi * min((t - t_on) / ramp, 1.0))))
    make = lambda: rotor_cyclic_system(rotor50, "compact", drive=AT_REST, loads=[load])
    fixed = run(make(), 1e-4, 0.06)
    variable = run(make(), 1e-4, 0.06, VariableBasis(50, threshold_rel=1e-3, reactivation="seed"))
    n_active = variable.arrays()["n_active"]
    assert np.all(n_active[:int(t_on / 1e-4)] == 50)
    assert n_active[-100:].mean() < 25
    after = slice(int(t_on / 1e-4), None)
    assert relative_rms(variable.arrays()["sensor_values"][after, 0], fixed.arrays()["sensor_values"][after, 0]) < 0.02


def test_discarded_energy_is_recorded_and_bounded(rotor50):
    eps = 1e-9
    basis = VariableBasis(50, threshold_abs=eps)
    result = run(rotor_cyclic_system(rotor50, "compact"), 1e-4, 0.05, basis)
    info = result.info
    assert info["deactivations"] > 0
    assert 0 <= info["discarded_energy"] < eps * info["deactivations"]
    assert info["discarded_energy"] == pytest.approx(sum(e[2] for e in basis.events))


def test_threshold_trades_accuracy_for_modes(rotor50):
    fixed = run(rotor_cyclic_system(rotor50, "compact"), 1e-4, 0.1).arrays()
    stats = []
    for thr in (1e-2, 1e-4, 1e-6):
        a = run(rotor_cyclic_system(rotor50, "compact"), 1e-4, 0.1, VariableBasis(50, threshold_rel=thr)).arrays()
        stats.append((relative_rms(a["sensor_values"][:, 0], fixed["sensor_values"][:, 0]), a["n_active"].mean()))
    errors, counts = np.array(stats).T
    assert np.all(np.diff(errors) < 0) and np.all(np.diff(counts) > 0), stats


@pytest.mark.parametrize("kwargs, match", [
    ({"threshold_rel": -1e-3}, "threshold_rel must be in \\[0, 1\\), got -0.001"),
    ({"threshold_rel": np.nan}, "threshold_rel must be in \\[0, 1\\), got nan"),
    ({"threshold_rel": 1.0}, "threshold_rel must be in \\[0, 1\\), got 1.0"),
    ({"threshold_abs": -1.0}, "threshold_abs must be finite and >= 0, got -1.0"),
    ({"threshold_abs": np.inf}, "threshold_abs must be finite and >= 0, got inf"),
    ({}, "needs threshold_abs > 0 or threshold_rel > 0"),
    ({"threshold_rel": 1e-3, "reactivation": "sometimes"}, "unknown reactivation rule 'sometimes'"),
    ({"threshold_rel": 1e-3, "energy": "kinetic"}, "unknown energy measure 'kinetic'"),
    ({"threshold_rel": 1e-3, "hysteresis": 0.5}, "hysteresis must be finite and >= 1, got 0.5"),
])
def test_bad_basis_settings(kwargs, match):
    with pytest.raises(SettingsError, match=match):
        VariableBasis(50, **kwargs)
