"""Spectral radius of the generalized-α one-step map about the steadily spinning rotor (SPEC §10).

The map x_n = (q, q̇, q̈, acc) ↦ x_{n+1} is the solver's own step (the numpy reference engine, exact
Newton to 1e-13, so that it is complex-analytic); its Jacobian comes from complex steps, one per state
coordinate, and is rotated back into the moving frame (dG = R(−Ωh) dF), where the steady state is a
fixed point. The base point is the closed-form steady spin, δ = ω²(Ω² − ω²)⁻¹ΦᵀMX, with consistent
velocities and accelerations. A radius > 1 means exponential growth of the discrete solution.

Schemes: "landed" (plain index-3), "projection" (the velocity/acceleration projection alone, W = 0),
"corotational" (the projection and generalizedAlpha.corotationalDrive at every spin: each step in the frame
turning at the drive's θ̇), "default" (the package's settings: the co-rotational step from
|θ̇|h ≥ generalizedAlpha.corotationalDriveThreshold = 1.5e-3 on, the projection alone below).

    python tools/stability_map.py [--quick] [--modes 1 10] [--forms compact 3d]
                                  [--schemes landed projection corotational default] [--readme]   # also benchmarks/stability_map.png

Writes out/stability_map.{csv,png} (the PNG: max radius over the modes and forms, against spin and
ρ∞, one panel per dt, one row per scheme).
"""
import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from fncf_exu.items.ramp_drive import ConstantSpin  # noqa: E402

RPM = 2 * np.pi / 60
SCHEMES = {   # generalizedAlpha settings of each scheme; "default": the package's defaults
    "landed": dict(projectVelocityAcceleration=False, corotationalDrive=False),
    "projection": dict(projectVelocityAcceleration=True, corotationalDrive=False),
    "corotational": dict(projectVelocityAcceleration=True, corotationalDrive=True, corotationalDriveThreshold=0.0),
    "default": {},
}


def _rho_derivatives(spec, theta):
    """ρ(θ), dρ/dθ, d²ρ/dθ² for a rotation about z (vec(A) forms: only the xy block turns)."""
    rho = spec.rho_of_angle(theta)
    rho_d = (spec.rho_of_angle(theta + 0.5 * np.pi) - spec.rho_of_angle(theta - 0.5 * np.pi)) / 2
    rho_dd = (spec.rho_of_angle(theta + np.pi) - rho) / 2
    return rho, rho_d, rho_dd


def _scheme(scheme, project):
    """The generalizedAlpha settings of a scheme name; ``project`` (old keyword) alone: True the
    co-rotational scheme, False the landed one."""
    if scheme is None:
        scheme = "corotational" if project else "landed"
    return SCHEMES[scheme]


def steady_spin_problem(model, form, rpm, rho_inf, dt, project=True, scheme=None):
    """(solver, problem, state) at the closed-form steady spin; the solver is the numpy reference with exact Newton."""
    import fncf_exu.system as fs
    from fncf_exu.solvers.generalized_alpha import GeneralizedAlpha, GeneralizedAlphaSettings, NewtonSettings, State
    omega = rpm * RPM
    mbs = fs.MainSystem()
    body = mbs.AddObject(fs.ObjectFNCF(model, form))
    mbs.AddConstraint(fs.PinnedReference(body))
    mbs.AddConstraint(fs.PrescribedRotation(ConstantSpin(omega), body))
    mbs.Assemble()
    problem = mbs.problem(None)
    lay, spec = problem.lay, problem.body.spec
    c = model.Phi.T @ (model.mass @ model.nodes.ravel())
    delta = omega ** 2 * c / (model.omega ** 2 - omega ** 2)
    rho, rho_d, rho_dd = _rho_derivatives(spec, 0.0)
    q, v, a = (np.zeros(lay.nq) for _ in range(3))
    q[lay.rho], v[lay.rho], a[lay.rho] = rho, omega * rho_d, omega ** 2 * rho_dd
    q[lay.delta] = delta
    for x, r in ((q, rho), (v, omega * rho_d), (a, omega ** 2 * rho_dd)):
        x[lay.gamma] = np.outer(delta, r).ravel()
    alpha = GeneralizedAlphaSettings(spectralRadius=rho_inf, **_scheme(scheme, project))
    newton = NewtonSettings(relativeTolerance=1e-13, useModifiedNewton=False, maxIterations=40)
    solver = GeneralizedAlpha(alpha, newton, engine="numpy")
    state = solver.initial_state(problem, 0.0, q, v)
    # the consistent accelerations of the initial solve, with q̈_δ = 0 (steady)
    state = State(0.0, q, v, state.a, state.a.copy(), state.lam)
    return solver, problem, state


def one_step_jacobian(solver, problem, state, dt, h_cs=1e-30):
    """Complex-step Jacobian of the step map, rotated back into the moving frame (4 nq × 4 nq)."""
    from fncf_exu.solvers.generalized_alpha import State
    nq = state.q.size
    x0 = np.concatenate([state.q, state.v, state.a, state.acc])
    lam = state.lam.astype(complex)
    J = np.empty((4 * nq, 4 * nq))
    for j in range(4 * nq):
        x = x0.astype(complex)
        x[j] += 1j * h_cs
        s = solver.step(problem, State(0.0, x[:nq], x[nq:2 * nq], x[2 * nq:3 * nq], x[3 * nq:], lam), dt, t1=dt)
        J[:, j] = np.concatenate([s.q, s.v, s.a, s.acc]).imag / h_cs
    phi = -float(np.real(problem.mbs.drive.angle(dt)))
    px, py = problem._px[problem._px < nq], problem._py[problem._px < nq]
    c, s = np.cos(phi), np.sin(phi)
    for block in range(4):
        ix, iy = px + block * nq, py + block * nq
        J[ix], J[iy] = c * J[ix] - s * J[iy], s * J[ix] + c * J[iy]
    return J


def spectral_radius(model, form, rpm, rho_inf, dt, project=True, scheme=None):
    solver, problem, state = steady_spin_problem(model, form, rpm, rho_inf, dt, project, scheme)
    J = one_step_jacobian(solver, problem, state, dt)
    return float(np.max(np.abs(np.linalg.eigvals(J))))


def spectral_radius_3d_split(model, rpm, rho_inf, dt, project=True, scheme=None):
    """3d form: (radius of the in-plane block, radius of the out-of-plane block). By the z → −z symmetry
    of a planar body the map does not couple t_z, A[2,0:2], A[0:2,2] (and their γ entries) to the rest."""
    solver, problem, state = steady_spin_problem(model, "3d", rpm, rho_inf, dt, project, scheme)
    J = one_step_jacobian(solver, problem, state, dt)
    lay, nq = problem.lay, state.q.size
    out = np.zeros(nq, dtype=bool)
    out[lay.t[2]] = True
    blocks = [lay.rho] + [lay.gamma[9 * k:9 * k + 9] for k in range(lay.ma)]
    for b in blocks:                      # vec(A) column-major: entries 2, 5 (z of columns 0, 1), 6, 7 (x, y of column 2)
        out[b[[2, 5, 6, 7]]] = True
    sel = np.tile(out, 4)
    assert np.max(np.abs(J[np.ix_(sel, ~sel)])) < 1e-12 and np.max(np.abs(J[np.ix_(~sel, sel)])) < 1e-12
    radius = lambda S: float(np.max(np.abs(np.linalg.eigvals(J[np.ix_(S, S)]))))
    return radius(~sel), radius(sel)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="coarse grid")
    p.add_argument("--modes", type=int, nargs="+", default=[1, 10])
    p.add_argument("--forms", nargs="+", default=["compact", "3d"])
    p.add_argument("--schemes", nargs="+", default=list(SCHEMES), choices=list(SCHEMES))
    p.add_argument("--out", default="out")
    p.add_argument("--readme", action="store_true", help="also write benchmarks/stability_map.png")
    args = p.parse_args(argv)
    import fncf_exu as fx
    full = fx.rotor_modal_model(max(args.modes))
    if args.quick:
        rpms = [100, 1000, 5000, 10000, 15000, 20000]
        rhos = [0.0, 0.5, 0.9, 0.99, 1.0]
    else:
        rpms = [100, 200, 500, 1000, 2000, 4000, 6000, 8000, 10000, 12500, 15000, 20000]
        rhos = [0.0, 0.25, 0.5, 0.7, 0.8, 0.85, 0.9, 0.95, 0.98, 0.99, 1.0]
    dts = [2.5e-5, 1e-4, 1e-3]
    schemes = args.schemes
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    start = time.perf_counter()
    for project in schemes:
        for modes in args.modes:
            model = full.truncated(modes)
            for form in args.forms:
                for dt in dts:
                    for rho in rhos:
                        for rpm in rpms:
                            r = spectral_radius(model, form, rpm, rho, dt, scheme=project)
                            rows.append(dict(scheme=project, modes=modes, form=form, dt=dt, rho_inf=rho, rpm=rpm,
                                             omega_h=rpm * RPM * dt, radius=r))
                print(f"scheme={project} modes={modes} form={form}: max radius "
                      f"{max(x['radius'] for x in rows if x['scheme'] == project and x['modes'] == modes and x['form'] == form):.12f}"
                      f" ({time.perf_counter() - start:.0f} s)", flush=True)
    with open(out / "stability_map.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    for project in schemes:
        sel = [x for x in rows if x["scheme"] == project]
        below = [x for x in sel if x["rpm"] * RPM < full.omega[0]]      # above ω_1 the spin is physically unstable
        print(f"scheme={project}: max radius − 1 = {max(x['radius'] for x in sel) - 1:.3e} over "
              f"{len(sel)} points; below the first critical speed ({full.omega[0] / RPM:.0f} rpm): "
              f"{max(x['radius'] for x in below) - 1:.3e} over {len(below)} points")
    paths = [out / "stability_map.png"] + ([ROOT / "benchmarks" / "stability_map.png"] if args.readme else [])
    plot(rows, rpms, rhos, dts, schemes, paths)
    print("wrote", ", ".join(str(x) for x in [out / "stability_map.csv"] + paths))


def plot(rows, rpms, rhos, dts, schemes, paths):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import TwoSlopeNorm
    fig, axes = plt.subplots(len(schemes), len(dts), figsize=(4.2 * len(dts), 3.6 * len(schemes)),
                             squeeze=False, constrained_layout=True)
    for i, project in enumerate(schemes):
        for j, dt in enumerate(dts):
            Z = np.array([[max(x["radius"] for x in rows if x["scheme"] == project and x["dt"] == dt
                               and x["rho_inf"] == rho and x["rpm"] == rpm) - 1 for rpm in rpms] for rho in rhos])
            ax = axes[i, j]
            im = ax.pcolormesh(np.arange(len(rpms) + 1), np.arange(len(rhos) + 1), np.sign(Z) * np.log10(1 + np.abs(Z) / 1e-9),
                               cmap="RdBu_r", norm=TwoSlopeNorm(0.0, -8, 8), shading="flat")
            for (a, b), z in np.ndenumerate(Z):
                if z > 1e-9:
                    ax.text(b + 0.5, a + 0.5, "×", ha="center", va="center", fontsize=7)
            ax.set_xticks(np.arange(len(rpms)) + 0.5, [f"{r:g}" for r in rpms], rotation=90, fontsize=7)
            ax.set_yticks(np.arange(len(rhos)) + 0.5, [f"{r:g}" for r in rhos], fontsize=7)
            ax.set_xlabel("spin [rpm]")
            ax.set_ylabel("ρ∞")
            ax.set_title(f"dt {dt:g} s, {project}", fontsize=9)
    cb = fig.colorbar(im, ax=axes, shrink=0.8)
    cb.set_label("sign(r−1)·log10(1 + |r−1|/1e-9);  × : r > 1 + 1e-9")
    fig.suptitle("spectral radius r of the one-step map about steady spin (max over modes 1/10, compact/3d)",
                 fontsize=10)
    for path in paths:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
