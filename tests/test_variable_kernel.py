"""The variable basis inside the compiled loop (kernels.integrate_variable): the same reduced equations, the
same inverses (by low-rank updates) and the same decisions as the Python-level set change."""
import numpy as np
import pytest

import fncf_exu.system as fs
import fncf_exu.system.main_system as ms
from fncf_exu.app.run import relative_rms
from fncf_exu.rotor.cases import rotor_cyclic_system
from fncf_exu.solvers import kernels
from fncf_exu.solvers.basis import VariableBasis
from fncf_exu.solvers.generalized_alpha import GeneralizedAlpha


def _sets(rng, m, n):
    masks = []
    mask = np.zeros(m, dtype=bool)
    mask[rng.choice(m, 3, replace=False)] = True
    for _ in range(n):          # mostly single-mode changes, as the rules make them, now and then several
        k = rng.choice(m, 1 if rng.random() < 0.8 else 3, replace=False)
        mask = mask.copy()
        mask[k] = ~mask[k]
        if not mask.any():
            mask[k[0]] = True
        masks.append(mask)
    return masks


def test_reduced_kernel_data_is_the_problems(rotor10):
    mbs = rotor_cyclic_system(rotor10, "compact", damping_ratio=0.02)
    full = mbs.problem(None)
    lay = ms._variable_layout(mbs)
    for mask in _sets(np.random.default_rng(1), 10, 8):
        keep_q, keep_c, qmap, cmap, S = kernels._set_unknowns(mask, lay[0], lay[1], lay[2], full.nq, full.nc)
        problem = mbs.problem(np.flatnonzero(mask))
        assert np.array_equal(S, problem.unknown_index)
        for mine, theirs in zip(kernels.reduce_kernel_data(full.kernel_data(), keep_q, qmap, cmap),
                                problem.kernel_data()):
            assert mine.dtype == theirs.dtype and np.array_equal(mine, theirs)


def test_chained_low_rank_updates_stay_the_inverse_of_the_submatrix(rotor10):
    mbs = rotor_cyclic_system(rotor10, "compact", damping_ratio=0.02)
    full = mbs.problem(None)
    q, _ = full.initial_coordinates()
    solver = GeneralizedAlpha()
    h = 1e-4
    T = solver._iteration_matrix(full, 0.0, q, np.zeros(full.nc), solver.beta_prime(h))
    lay = ms._variable_layout(mbs)
    unknowns = lambda mask: kernels._set_unknowns(mask, lay[0], lay[1], lay[2], full.nq, full.nc)[4]
    masks = _sets(np.random.default_rng(2), 10, 60)
    S = unknowns(masks[0])
    G = np.linalg.inv(T[np.ix_(S, S)])
    ways = []
    for mask in masks[1:]:
        S_new = unknowns(mask)
        G, how = kernels.set_inverse(G, S, S_new, T, np.zeros((0, 0)), True)
        ways.append(how)
        S = S_new
        exact = np.linalg.inv(T[np.ix_(S, S)])
        assert np.abs(G - exact).max() <= 1e-9 * np.abs(exact).max()
    assert ways.count(0) > 0.7 * len(ways)        # small changes go by the update, not a fresh inverse


@pytest.mark.parametrize("rule, project", [("predictive", True), ("predictive", False), ("seed", True)])
def test_in_kernel_set_changes_reproduce_the_python_level_ones(rotor10, monkeypatch, rule, project):
    out = {}
    for in_kernel in (False, True):
        monkeypatch.setattr(ms, "IN_KERNEL_SELECTION", in_kernel)
        mbs = rotor_cyclic_system(rotor10, "compact", damping_ratio=0.02)
        settings = fs.time_step_settings(1e-4, 0.1)
        settings.timeIntegration.generalizedAlpha.projectVelocityAcceleration = project
        fs.SolveStatic(mbs, settings)
        basis = VariableBasis(10, threshold_rel=1e-3, reactivation=rule)
        out[in_kernel] = (fs.SolveDynamic(mbs, settings, basis=basis), basis)
    (a, ba), (b, bb) = out[False], out[True]
    assert b.info["set_changes"] > 5
    assert np.array_equal(a.active_modes, b.active_modes)
    assert ba.reactivations == bb.reactivations and len(ba.events) == len(bb.events)
    assert np.allclose(np.array(ba.events), np.array(bb.events), rtol=1e-8, atol=0)
    assert relative_rms(b.arrays()["sensor_values"][:, 0], a.arrays()["sensor_values"][:, 0]) < 1e-9
    assert np.array_equal(ba.dwell_until, bb.dwell_until)
