"""The compiled projection with frame reuse (cached, rotated Pc in its dense/sparse split, sweeps on the
remaining violation) against the exact mass-orthogonal projection (numpy ``project_state``), SPEC §10."""
import numpy as np
import pytest

import fncf_exu as fx
from fncf_exu.rotor.cases import rotor_cyclic_system
from fncf_exu.solvers import kernels
from fncf_exu.solvers.generalized_alpha import GeneralizedAlpha, GeneralizedAlphaSettings, NewtonSettings


@pytest.fixture(scope="module")
def loaded_states():
    """Unprojected states of rotor-cyclic (10 modes) once the load acts: δ away from the template's, the
    frame turned, and velocity/acceleration violations of 1e-7 / 1e-4 relative."""
    mbs = rotor_cyclic_system(fx.rotor_modal_model(10))
    problem = mbs.problem(None)
    off = GeneralizedAlpha(GeneralizedAlphaSettings(projectVelocityAcceleration=False), NewtonSettings())
    h = 1e-4
    q0, v0 = problem.initial_coordinates(0.0)
    state = off.initial_state(problem, 0.0, q0, v0)
    states = []
    for k in range(1, 2601):
        state = off.step(problem, state, h, k, t1=k * h)
        if k > 2000 and k % 150 == 0:
            states.append(state)
    return mbs, problem, states


def test_split_reproduces_columns(loaded_states):
    mbs, problem, states = loaded_states
    solver = GeneralizedAlpha(GeneralizedAlphaSettings(), NewtonSettings())
    Pc, _, split = solver.projection_columns(problem, states[0].t, states[0].q)
    nq, nc = problem.nq, problem.nc
    rng = np.random.default_rng(1)
    g, d, work = rng.standard_normal(nc), np.empty(nq + nc), np.empty(2 * (nq + 2 * nc))
    for q_only, rows in ((True, nq), (False, nq + nc)):
        kernels._apply_columns(split, g, d[:rows], work, q_only)
        ref = Pc[:rows] @ g
        assert np.max(np.abs(d[:rows] - ref)) <= 1e-14 * np.max(np.abs(ref))
    g2 = rng.standard_normal((2, nc))
    lam_rows = np.empty((2, nc))
    kernels._lam_block(split, g2, lam_rows, work, nq)
    ref = g2 @ Pc[nq:].T
    assert np.max(np.abs(lam_rows - ref)) <= 1e-14 * np.max(np.abs(ref))
    assert split[0].size + split[6].size < Pc.size   # no entry twice, round-off entries dropped


def test_compiled_projection_matches_exact(loaded_states):
    mbs, problem, states = loaded_states
    nq, nc = problem.nq, problem.nc
    exact = GeneralizedAlpha(GeneralizedAlphaSettings(), NewtonSettings(useModifiedNewton=False), engine="numpy")
    compiled = GeneralizedAlpha(GeneralizedAlphaSettings(), NewtonSettings())
    c_acc = (1 - exact.alpha_f) / (1 - exact.alpha_m)
    P = problem.kernel_data()
    px, py = problem._px, problem._py
    qsel, csel = px < nq, px >= nq
    g, d = np.empty(nc), np.empty(nq + nc)
    violated = 0.0
    for st in states:
        t1 = st.t
        F = np.ascontiguousarray(problem.F(t1), dtype=float)
        F1 = np.ascontiguousarray(mbs.function_rates(t1), dtype=float)
        F2 = np.ascontiguousarray(mbs.function_accelerations(t1), dtype=float)
        q = np.array(st.q, dtype=float)
        v, a, acc, lam = (np.array(x, dtype=float) for x in (st.v, st.a, st.acc, st.lam))
        gmax, xmax = kernels._level_rows(1, q, v, a, F, F1, F2, P, g)
        violated = max(violated, gmax / xmax)
        v_e, a_e, acc_e, lam_e = exact.project_state(problem, t1, q, v, a, acc, lam, c_acc)
        Pc, frame, split = compiled.projection_columns(problem, t1, q)
        dense = kernels.split_columns(Pc, nq, dense_fraction=-1.0,      # all of Pc as one block: no split
                                      woodbury=split[8:10] + (split[10].copy(),) + split[11:])
        lam_dense = lam.copy()
        for lam_x, sp in ((lam_dense, dense), (lam, split)):
            vx, ax, accx = (np.array(x, dtype=float) for x in (st.v, st.a, st.acc))
            weighted = False                # the acceleration level reuses the velocity level's weights
            for level in range(2):
                weighted = kernels._project_level(vx if level == 0 else ax, lam_x, level, q, vx, ax, F, F1, F2, P,
                                                  sp, frame[0], problem._rot[0], problem._rot[1], px[qsel],
                                                  py[qsel], px[csel] - nq, py[csel] - nq, 2, True, accx, c_acc, g,
                                                  d, kernels.projection_level_work(nq, nc), weighted)[2]
            assert weighted
            for x, x_e in ((vx, v_e), (ax, a_e), (accx, acc_e)):
                assert np.max(np.abs(x - x_e)) <= 1e-13 * np.max(np.abs(x_e))
        # λ takes the multiplier rows of the template's Pc, not refined: the split must not change it
        assert np.max(np.abs(lam - lam_dense)) <= 1e-13 * np.max(np.abs(lam_e))
    assert violated > 1e-8                         # the states did need projecting
