"""Prototype (numpy, SPEC §10 free spin): generalized-α applied in a frame turning at the body's own spin W.

Per step, the rotating coordinate pairs (problem._px/_py: ρ, γ, q_t about the origin) are written in a frame that
turns at the constant rate W = the frame's spin at the step start, anchored at t_n (y = x, ẏ = ẋ − WJx,
ÿ = ẍ − 2WJẏ + W²y, acc alike); the Newmark/α relations act on y, the equations of motion stay inertial and are
evaluated at x = R(Wh) y etc. State stays inertial (q, q̇, q̈, acc): nothing new is carried. A pure spin is then a
fixed point (y constant), so ω is kept; W = 0 is the landed scheme exactly. Exact Newton, exact projection.

    python tools/corotational_spin.py [--modes 10] [--form compact] [--dt 1e-4] [--t-end 1.0]
"""
import argparse
import sys
from pathlib import Path

import numpy as np
import scipy.linalg as la

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
RPM = 2 * np.pi / 60


def pair_ops(problem):
    nq = problem.nq
    sel = problem._px < nq
    px, py = problem._px[sel], problem._py[sel]

    def Jop(x):
        out = np.zeros_like(x)
        out[px], out[py] = -x[py], x[px]
        return out

    P = np.zeros(nq)
    P[px] = P[py] = 1.0
    Jm = np.zeros((nq, nq))
    Jm[py, px], Jm[px, py] = 1.0, -1.0
    return Jop, P, Jm


def frame_rate(problem, q, v):
    c, s = problem._rot
    return float((q[c] * v[s] - q[s] * v[c]) / (q[c] ** 2 + q[s] ** 2))


def corotational_step(solver, problem, st, h, t1, W, tol=1e-13):
    am, af, gm, bt = solver.alpha_m, solver.alpha_f, solver.gamma, solver.beta
    ca = (1 - af) / (1 - am)
    Jop, P, Jm = pair_ops(problem)
    nq, nc = problem.nq, problem.nc
    y = st.q
    yd = st.v - W * Jop(st.q)
    ydd = st.a - 2 * W * Jop(yd) + W * W * P * y
    accy = st.acc - 2 * W * Jop(yd) + W * W * P * y
    accb = (af * ydd - am * accy) / (1 - am)
    qb = y + h * yd + h * h * (0.5 - bt) * accy
    vb = yd + h * (1 - gm) * accy
    phi = W * h
    sel = problem._px < nq
    px, py = problem._px[sel], problem._py[sel]
    cph, sph = np.cos(phi), np.sin(phi)

    def rot(x):
        out = x.copy()
        out[px], out[py] = cph * x[px] - sph * x[py], sph * x[px] + cph * x[py]
        return out
    I = np.eye(nq)
    # the affine maps u = ÿ_{n+1} → (q, v, a) (R commutes with J and P)
    Rm = np.column_stack([rot(e) for e in I])
    dq = h * h * bt * ca * Rm
    dv = Rm @ (gm * h * ca * I + W * h * h * bt * ca * Jm)
    da = Rm @ (I + 2 * W * gm * h * ca * Jm - W * W * h * h * bt * ca * np.diag(P))

    def unpack(u):
        acc1 = accb + ca * u
        y1 = qb + h * h * bt * acc1
        yd1 = vb + h * gm * acc1
        return rot(y1), rot(yd1 + W * Jop(y1)), rot(u + 2 * W * Jop(yd1) - W * W * P * y1), \
            rot(acc1 + 2 * W * Jop(yd1) - W * W * P * y1)

    u, lam = ydd.copy(), st.lam.copy()
    for it in range(40):
        q, v, a, acc = unpack(u)
        r = problem.residual(t1, q, a, lam, v)
        g = problem.constraints(t1, q)
        Kt, Cq = problem.jacobians(t1, q, lam)
        Jn = np.block([[problem.mass @ da + Kt @ dq + problem.damping @ dv, Cq.T], [Cq @ dq, np.zeros((nc, nc))]])
        d = la.solve(Jn, -np.concatenate([r, g]))
        u, lam = u + d[:nq], lam + d[nq:]
        if np.max(np.abs(d[:nq])) * h * h <= tol * max(1.0, np.max(np.abs(q))) and np.max(np.abs(g)) < 1e-13:
            break
    q, v, a, acc = unpack(u)
    from fncf_exu.solvers.generalized_alpha import State
    if solver.alpha_settings.projectVelocityAcceleration:
        v, a, acc, lam = solver.project_state(problem, t1, q, v, a, acc, lam, ca)
    return State(t1, q, v, a, acc, lam, float(np.max(np.abs(problem.constraints(t1, q)))))


def free_spin(model, rpm, rho_inf, dt, t_end, form="compact", corotational=True, project=True, modal_velocities=None):
    """ω_z(t_end)/ω(0) − 1 of the free pinned rotor from its steady deflection (as tools/free_spin.py)."""
    import fncf_exu.system as fs
    from fncf_exu.solvers.generalized_alpha import GeneralizedAlpha, GeneralizedAlphaSettings, NewtonSettings
    runpy_free = __import__("runpy").run_path(str(ROOT / "tools" / "free_spin.py"))
    w0 = rpm * RPM
    mbs = fs.MainSystem()
    body = mbs.AddObject(fs.ObjectFNCF(model, form, initialAngularVelocity=[0.0, 0.0, w0],
                                       initialModalCoordinates=runpy_free["steady_deflection"](model, w0),
                                       initialModalVelocities=modal_velocities))
    mbs.AddConstraint(fs.PinnedReference(body))
    mbs.Assemble()
    problem = mbs.problem(None)
    solver = GeneralizedAlpha(GeneralizedAlphaSettings(spectralRadius=rho_inf, projectVelocityAcceleration=project),
                              NewtonSettings(relativeTolerance=1e-13, useModifiedNewton=False), engine="numpy")
    q0, v0 = problem.initial_coordinates(0.0)
    st = solver.initial_state(problem, 0.0, q0, v0)
    n = int(round(t_end / dt))
    for k in range(1, n + 1):
        W = frame_rate(problem, st.q, st.v) if corotational else 0.0
        st = corotational_step(solver, problem, st, dt, k * dt, W)
    return 1 - frame_rate(problem, st.q, st.v) / w0, st


def convergence(model, rpm=3000, rho_inf=0.9, t_end=0.02, hs=(4e-4, 2e-4, 1e-4), h_ref=1.25e-5, amplitude=0.05):
    """Errors in q(t_end) (max-norm relative) of both schemes against a fine run of each, for a free rotor that
    vibrates (initial modal velocities ``amplitude`` m/s in every mode): ω then varies, so this tests order."""
    dv = amplitude * np.ones(model.n_modes)
    out = {}
    for cor in (False, True):
        ref = free_spin(model, rpm, rho_inf, h_ref, t_end, corotational=cor, modal_velocities=dv)[1].q
        errs = [np.max(np.abs(free_spin(model, rpm, rho_inf, h, t_end, corotational=cor, modal_velocities=dv)[1].q
                              - ref)) / np.max(np.abs(ref)) for h in hs]
        out[cor] = (errs, ref)
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--modes", type=int, default=10)
    p.add_argument("--form", default="compact")
    p.add_argument("--dt", type=float, default=1e-4)
    p.add_argument("--t-end", type=float, default=1.0)
    p.add_argument("--rpm", type=float, nargs="+", default=[100, 1000, 3000])
    p.add_argument("--rho", type=float, nargs="+", default=[0.5, 0.9, 1.0])
    args = p.parse_args(argv)
    import fncf_exu as fx
    model = fx.rotor_modal_model(args.modes)
    for rpm in args.rpm:
        for rho in args.rho:
            loss_c, st = free_spin(model, rpm, rho, args.dt, args.t_end, args.form, True)
            print(f"{args.form} {rpm:g} rpm ρ∞ {rho}: loss corotational {loss_c:.3e}  |c| {st.constraint_residual:.1e}",
                  flush=True)


if __name__ == "__main__":
    main()
