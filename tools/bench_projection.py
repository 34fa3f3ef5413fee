"""Cost and effect of the velocity/acceleration projection (SPEC §10) on rotor-cyclic.

rotor-cyclic, 50 modes, compact form, dt 1e-4, 1 s, fixed basis, in two setups: the landed one (undamped,
from rest) and the command line's default (``fncf-exu run rotor-cyclic``: modal damping ζ 0.02, static
start). For each, with ``generalizedAlpha.projectVelocityAcceleration`` on and off, alternating: the step time
(``info["stepping_time_s"]``, inside the compiled step kernels) and the run's wall time (which adds the run's
set-up: the iteration matrix and, with the projection, its one inverse per active set), each as the median of
the per-pair ratios and the ratio of the fastest runs; the probe deflection's relative RMS change. Then the compiled projection (constraint-row sweeps with the cached, rotated inverse)
against the exact mass-orthogonal projection of the numpy reference at the same states.

    python tools/bench_projection.py [--repeats 7] [--sweeps 2] [--out out]
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


SETUPS = {"landed (undamped, from rest)": (0.0, False), "default (zeta 0.02, static start)": (None, True)}


def run(model, project, sweeps, basis=None, multipliers=True, damping_ratio=0.0, static=False):
    import fncf_exu.system as fs
    from fncf_exu.rotor.cases import DEFAULT_DAMPING_RATIO, rotor_cyclic_system
    s = fs.time_step_settings(1e-4, 1.0)
    s.timeIntegration.generalizedAlpha.projectVelocityAcceleration = project
    s.timeIntegration.generalizedAlpha.projectionRefinementSweeps = sweeps
    s.timeIntegration.generalizedAlpha.projectMultipliers = multipliers
    mbs = rotor_cyclic_system(model, damping_ratio=DEFAULT_DAMPING_RATIO if damping_ratio is None else damping_ratio)
    if static:
        fs.SolveStatic(mbs, s)
    return fs.SolveDynamic(mbs, s, basis=basis)


def projection_accuracy(model, sweeps, n_states=20):
    """max over states of |x_compiled − x_exact| / |x_exact| for q̇ and q̈, after one rotor-cyclic step
    from states sampled along a run (each state is taken before its projection)."""
    import fncf_exu.system as fs
    from fncf_exu.rotor.cases import rotor_cyclic_system
    from fncf_exu.solvers.generalized_alpha import GeneralizedAlpha, GeneralizedAlphaSettings, NewtonSettings
    mbs = rotor_cyclic_system(model)
    problem = mbs.problem(None)
    off = GeneralizedAlpha(GeneralizedAlphaSettings(projectVelocityAcceleration=False), NewtonSettings(), engine="numpy")
    exact = GeneralizedAlpha(GeneralizedAlphaSettings(), NewtonSettings(useModifiedNewton=False), engine="numpy")
    compiled = GeneralizedAlpha(GeneralizedAlphaSettings(projectionRefinementSweeps=sweeps), NewtonSettings())
    h = 1e-4
    q0, v0 = problem.initial_coordinates(0.0)
    state = off.initial_state(problem, 0.0, q0, v0)
    worst = {"v": 0.0, "a": 0.0, "violation_v_before": 0.0}
    for k in range(1, 3001):
        t1 = k * h
        state = off.step(problem, state, h, k, t1=t1)     # unprojected: the largest violations
        if k % (3000 // n_states):
            continue
        c_acc = (1 - off.alpha_f) / (1 - off.alpha_m)
        v_e, a_e, _, _ = exact.project_state(problem, t1, state.q, state.v, state.a, state.acc, state.lam, c_acc)
        v, a, acc, lam = (np.array(x, dtype=float) for x in (state.v, state.a, state.acc, state.lam))
        compiled_projection(compiled, problem, t1, state.q, v, a, acc, lam, c_acc, sweeps)
        worst["v"] = max(worst["v"], np.max(np.abs(v - v_e)) / np.max(np.abs(v_e)))
        worst["a"] = max(worst["a"], np.max(np.abs(a - a_e)) / np.max(np.abs(a_e)))
        g = problem.jacobians(t1, state.q, state.lam)[1] @ state.v + problem.velocity_constraint_term(t1, state.q)
        worst["violation_v_before"] = max(worst["violation_v_before"], np.max(np.abs(g)) / np.max(np.abs(state.v)))
    return worst


def compiled_projection(solver, problem, t1, q, v, a, acc, lam, c_acc, sweeps):
    """The kernel's projection branch of ``integrate`` at one state, in place (frame reuse, exact factors, or refined)."""
    from fncf_exu.solvers import kernels
    mbs, P, nq, nc = problem.mbs, problem.kernel_data(), q.size, lam.size
    F = np.ascontiguousarray(problem.F(t1), dtype=float)
    F1 = np.ascontiguousarray(mbs.function_rates(t1), dtype=float)
    F2 = np.ascontiguousarray(mbs.function_accelerations(t1), dtype=float)
    q = np.array(q, dtype=float)
    g, d, y = np.empty(nc), np.empty(nq + nc), np.empty(nq + nc)
    pconst = kernels.projection_constants(P, nq, True)
    if problem._rot[0] < 0 and pconst[0][0] <= 0.0:
        Ainv = solver.projection_inverse(problem, t1, q).copy()
        A_work = np.empty((nq + nc, nq + nc))
        for level in range(2):
            kernels._project_level_refined(v if level == 0 else a, lam, level, q, v, F, F1, F2, P, Ainv, A_work,
                                           True, acc, c_acc, g, d, y, 8 + sweeps, pconst, np.empty(2 * nq + nc))
        return
    if problem._rot[0] < 0:
        pw = kernels.projection_work(nq, nc, pconst, P)
        kernels.projection_factor(q, F, P, pconst, pw)
        for level in range(2):
            kernels._project_level_direct(v if level == 0 else a, lam, level, q, v, F, F1, F2, P, pconst, pw, True,
                                          acc, c_acc, g)
        return
    Pc, frame, split = solver.projection_columns(problem, t1, q)
    px, py = problem._px, problem._py
    qsel, csel = px < nq, px >= nq
    weighted = False
    for level in range(2):
        weighted = kernels._project_level(v if level == 0 else a, lam, level, q, v, a, F, F1, F2, P, split,
                                          frame[0], problem._rot[0], problem._rot[1], px[qsel], py[qsel],
                                          px[csel] - nq, py[csel] - nq, sweeps, True, acc, c_acc, g, d,
                                          kernels.projection_level_work(nq, nc), weighted)[2]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--sweeps", type=int, default=2)
    p.add_argument("--no-multipliers", action="store_true", help="projectMultipliers = False")
    p.add_argument("--out", default="out")
    args = p.parse_args(argv)
    import fncf_exu as fx
    from fncf_exu.app.run import relative_rms
    from fncf_exu.solvers.kernels import warm_up
    warm_up()
    model = fx.rotor_modal_model(50)
    run(model, True, args.sweeps)                         # compile/load, not timed
    summary = {"case": "rotor-cyclic, 50 modes, compact, dt 1e-4, 1 s, fixed basis", "setups": {}}
    for name, (zeta, static) in SETUPS.items():
        walls = {True: [], False: []}
        steps = {True: [], False: []}
        results = {}
        for rep in range(args.repeats):
            for project in ((True, False) if rep % 2 else (False, True)):
                r = run(model, project, args.sweeps, multipliers=not args.no_multipliers, damping_ratio=zeta,
                        static=static)
                walls[project].append(r.info["wall_time_s"])
                steps[project].append(r.info["stepping_time_s"])
                results[project] = r
        ratios = [a / b for a, b in zip(walls[True], walls[False])]
        step_ratios = [a / b for a, b in zip(steps[True], steps[False])]
        summary["setups"][name] = {
            "step_on_s": float(np.median(steps[True])), "step_off_s": float(np.median(steps[False])),
            "step_extra_cost_percent": 100 * (float(np.median(step_ratios)) - 1),
            "step_extra_cost_percent_fastest_runs": 100 * (min(steps[True]) / min(steps[False]) - 1),
            "step_ratios": [round(x, 4) for x in step_ratios],
            "set_up_on_s": float(np.median(np.array(walls[True]) - np.array(steps[True]))),
            "set_up_off_s": float(np.median(np.array(walls[False]) - np.array(steps[False]))),
            "wall_on_s": float(np.median(walls[True])), "wall_off_s": float(np.median(walls[False])),
            "median_ratio": float(np.median(ratios)), "ratios": [round(x, 4) for x in ratios],
            "extra_cost_percent": 100 * (float(np.median(ratios)) - 1),
            "extra_cost_percent_fastest_runs": 100 * (min(walls[True]) / min(walls[False]) - 1),
            "probe_relative_rms_change": relative_rms(results[True].arrays()["sensor_values"][:, 0],
                                                      results[False].arrays()["sensor_values"][:, 0]),
            "newton_iterations_on": results[True].info["newton_iterations"],
            "newton_iterations_off": results[False].info["newton_iterations"],
        }
        print(name, {k: v for k, v in summary["setups"][name].items() if "ratios" not in k}, file=sys.stderr)
    summary.update({"compiled_vs_exact_projection": projection_accuracy(model, args.sweeps), "sweeps": args.sweeps,
                    "multipliers": not args.no_multipliers})
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_projection.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
