"""The compiled projection without frame reuse (one exact Schur-complement solve per level from the step's own
factors, kernels.projection_factor) against the exact mass-orthogonal projection of the numpy reference path
(``project_state``: an LU of the full [[M, C_qᵀ], [C_q, 0]]), on unprojected states of the multibody scenarios."""
import numpy as np
import pytest

from fncf_exu.multibody_scenarios import (PendulumFlexible, SliderCrankFlexible, pendulum_flexible_system,
                                          slider_crank_flexible_system)
from fncf_exu.solvers import kernels
from fncf_exu.solvers.generalized_alpha import GeneralizedAlpha, GeneralizedAlphaSettings, NewtonSettings

CASES = {"pendulum-flexible": (PendulumFlexible, pendulum_flexible_system),
         "slider-crank-flexible": (SliderCrankFlexible, slider_crank_flexible_system)}


@pytest.mark.parametrize("name", CASES)
def test_direct_projection_matches_exact(name):
    scenario_type, make = CASES[name]
    scenario = scenario_type()
    model = (scenario.beam if hasattr(scenario, "beam") else scenario.rod).model()
    mbs = make(model, scenario)
    problem = mbs.problem(None)
    assert problem._rot[0] < 0                        # no frame reuse: the direct path
    P, nq, nc = problem.kernel_data(), problem.nq, problem.nc
    pconst = kernels.projection_constants(P, nq, True)
    assert pconst[0][0] > 0.0 and pconst[3].size > 0  # M_RR regular, massless coordinates present
    off = GeneralizedAlpha(GeneralizedAlphaSettings(projectVelocityAcceleration=False), NewtonSettings())
    exact = GeneralizedAlpha(GeneralizedAlphaSettings(), NewtonSettings(useModifiedNewton=False), engine="numpy")
    c_acc = (1 - off.alpha_f) / (1 - off.alpha_m)
    h = 1e-4
    q0, v0 = problem.initial_coordinates(0.0)
    state = off.initial_state(problem, 0.0, q0, v0)
    checked = 0
    for k in range(1, 801):
        state = off.step(problem, state, h, k, t1=k * h)
        if k % 200:
            continue
        t1 = k * h
        q = np.asarray(state.q, dtype=float)
        v_e, a_e, acc_e, lam_e = exact.project_state(problem, t1, q, state.v, state.a, state.acc, state.lam, c_acc)
        v, a, acc, lam = (np.array(x, dtype=float) for x in (state.v, state.a, state.acc, state.lam))
        F = np.ascontiguousarray(problem.F(t1), dtype=float)
        F1 = np.ascontiguousarray(mbs.function_rates(t1), dtype=float)
        F2 = np.ascontiguousarray(mbs.function_accelerations(t1), dtype=float)
        g = np.empty(nc)
        g_before = np.empty(nc)
        kernels._level_rows(0, q, v, v, F, F1, F2, P, g_before)
        pw = kernels.projection_work(nq, nc, pconst, P)
        kernels.projection_factor(q, F, P, pconst, pw)
        for level in range(2):
            kernels._project_level_direct(v if level == 0 else a, lam, level, q, v, F, F1, F2, P, pconst, pw, True,
                                          acc, c_acc, g)
        assert np.abs(g_before).max() > 1e-12 * np.abs(v).max()       # there was something to project
        for got, ref in ((v, v_e), (a, a_e), (acc, acc_e), (lam, lam_e)):
            assert np.abs(got - ref).max() <= 1e-11 * np.abs(ref).max()
        checked += 1
    assert checked == 4


def test_factors_kept_across_steps_are_those_from_scratch():
    """projection_factor keeps W's columns and S's entries of the rows of C_q whose terms kept their values (the
    slider-crank's joints on node sets): along a run they are bitwise the factors built from scratch, and rows are
    kept (the shortcut is taken)."""
    scenario = SliderCrankFlexible()
    mbs = slider_crank_flexible_system(scenario.rod.model(), scenario)
    problem = mbs.problem(None)
    P, nq, nc = problem.kernel_data(), problem.nq, problem.nc
    pconst = kernels.projection_constants(P, nq, True)
    off = GeneralizedAlpha(GeneralizedAlphaSettings(projectVelocityAcceleration=False), NewtonSettings())
    h = 1e-4
    q0, v0 = problem.initial_coordinates(0.0)
    state = off.initial_state(problem, 0.0, q0, v0)
    kept = kernels.projection_work(nq, nc, pconst, P)
    n_kept = []
    for k in range(1, 41):
        state = off.step(problem, state, h, k, t1=k * h)
        q = np.asarray(state.q, dtype=float)
        F = np.ascontiguousarray(problem.F(k * h), dtype=float)
        kernels.projection_factor(q, F, P, pconst, kept)
        fresh = kernels.projection_work(nq, nc, pconst, P)
        kernels.projection_factor(q, F, P, pconst, fresh)
        n_kept.append(nc - int(kept[11].sum()))
        for a, b in ((kept[0], fresh[0]), (kept[2], fresh[2]), (kept[3], fresh[3])):   # W, LU of S, pivots
            assert np.array_equal(a, b)
    assert n_kept[0] == 0 and min(n_kept[1:]) > 0          # the first call builds all, later ones keep rows
