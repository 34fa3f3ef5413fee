#+++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++
# This is an fncf-exu example, in the style of Exudyn's examples
#
# Details:  plate-clamped (SPEC §11): a plate clamped along one edge's node set, a force on its free end.
#           The FNCF body's modes are fixed-interface modes (the clamped node set held), and its frame is
#           joined to ground by a RigidJoint: the frame *is* the clamp, so the FNCF body is the clamped FE
#           structure in the span of its modes. Outputs the first three bending frequencies of the assembled,
#           constrained system (ComputeODE2Eigenvalues) and the static tip deflection (SolveStaticLinear),
#           against Euler–Bernoulli and Timoshenko cantilever values and a direct FE solve of the same mesh.
#
#           Default: a steel strip 0.3 m × 0.01 m, 0.01 m thick (L/h = 30: the Timoshenko shear correction
#           of the third bending frequency is −1.4 %, so the converged plane-stress answer lies within 3 %
#           of Euler–Bernoulli; at L/h = 15 it would be −4.9 %), 480 × 16 square cells of P1 triangles,
#           12 modes, −10 N along y on the free end (spread as a uniform traction: a point force on one
#           node of a 2D continuum has a singular displacement there).
#
#           python scenarios/plate_clamped.py [--ny 16] [--modes 12] [--force -10] [--out out/plate-clamped]
#           python scenarios/plate_clamped.py --mesh FILE [--length-unit mm] [--clamp-x X] [--material steel]
#
#           With --mesh, the clamped node set is the nodes on the line x = --clamp-x (default: the mesh's
#           smallest x), the force acts on the nodes of the farthest edge along x, and the beam references
#           assume a uniform rectangular strip along x (length from the clamp to that edge, height the
#           mesh's extent in y, thickness --thickness).
#
# Writes:   summary.json (every figure, with units), result.npz (frequencies, mode shapes, static
#           displacement), modes.png (the first three bending mode shapes).
#+++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++++
import argparse
import dataclasses
import json
import sys
import time

import numpy as np

import fncf_exu as fx
from fncf_exu import system as fs
from fncf_exu.app.run import check_output_dir, parse_material, versions
from fncf_exu.fem.modal import clamped_modes
from fncf_exu.fem.shapes import edge_nodes
from fncf_exu.multibody_plate import (PlateClamped, bending_modes, edge_weights, nodal_displacements,
                                      plate_clamped_system)


# ---- cantilever references (textbook formulas; the tests check them against a separate derivation) ------
def euler_bernoulli_cantilever_hz(E, I, rho, A, L, n=3):
    """f_n = (β_n L)² / (2π L²) · sqrt(EI / ρA), β_n L the roots of cos x cosh x = −1."""
    from scipy.optimize import brentq
    roots = [brentq(lambda x: np.cos(x) + 1.0 / np.cosh(x), (k + 0.5) * np.pi - 1.2, (k + 0.5) * np.pi + 1.2)
             for k in range(n)]
    return np.array(roots) ** 2 / (2 * np.pi * L ** 2) * np.sqrt(E * I / (rho * A))


def timoshenko_cantilever_hz(E, nu, rho, b, h, L, n=3):
    """Bending frequencies with shear (Cowper's κ) and rotary inertia: roots of the clamped-free 2×2 minor of
    the transfer matrix of [w, ψ, M, Q]' (w' = ψ + Q/κGA, ψ' = M/EI, M' = −Q − ρIω²ψ, Q' = −ρAω²w)."""
    from scipy.linalg import expm
    from scipy.optimize import brentq
    G, kappa = E / (2 * (1 + nu)), 10 * (1 + nu) / (12 + 11 * nu)
    A, I = b * h, b * h ** 3 / 12

    def det(w):
        T = expm(L * np.array([[0, 1, 0, 1 / (kappa * G * A)], [0, 0, 1 / (E * I), 0],
                               [0, -rho * I * w * w, 0, -1], [-rho * A * w * w, 0, 0, 0]]))
        return np.linalg.det(T[2:, 2:])

    guess = 2 * np.pi * euler_bernoulli_cantilever_hz(E, I, rho, A, L, n)
    grid = np.linspace(0.5 * guess[0], 1.02 * guess[-1], 40 * n)
    values = [det(w) for w in grid]
    roots = [brentq(det, a, b) for a, b, fa, fb in zip(grid[:-1], grid[1:], values[:-1], values[1:])
             if np.sign(fa) != np.sign(fb)]
    return np.array(roots[:n]) / (2 * np.pi)


def cantilever_tip_deflection(F, E, nu, b, h, L):
    """(Euler–Bernoulli F L³/3EI, Timoshenko: plus the shear term F L/κGA)."""
    I, G, kappa = b * h ** 3 / 12, E / (2 * (1 + nu)), 10 * (1 + nu) / (12 + 11 * nu)
    w = F * L ** 3 / (3 * E * I)
    return w, w + F * L / (kappa * G * b * h)


# ---- the plate ------------------------------------------------------------------------------------------
def build(args):
    """(scenario, mesh, clamped nodes, tip nodes, geometry) from the command line."""
    material = parse_material(args.material)
    material = dataclasses.replace(material, thickness=args.thickness)
    if args.mesh is None:
        if args.ny < 1 or args.ny % 2:
            raise fx.SettingsError(f"--ny must be an even integer >= 2 (a centre line), got {args.ny!r}")
        nx = int(round(args.ny * args.length / args.height))      # square cells
        sc = PlateClamped(args.length, args.height, nx, args.ny, material, args.modes, args.force)
        mesh = sc.mesh()
        return sc, mesh, sc.clamped_nodes(mesh), sc.tip_nodes(mesh), {"length": sc.length, "height": sc.height}
    from fncf_exu.app.cli import read_mesh_warning
    from fncf_exu.fem.mesh import LENGTH_UNITS
    unit = LENGTH_UNITS[args.length_unit]
    mesh = read_mesh_warning(args.mesh, args.length_unit, prog="plate_clamped.py")
    x = mesh.nodes[:, 0]
    x_clamp = float(x.min()) if args.clamp_x is None else float(args.clamp_x) * unit
    tol = 1e-6 * float(np.ptp(mesh.nodes, axis=0).max())
    clamped = edge_nodes(mesh, x=x_clamp, tol=tol)
    if clamped.size < 2:
        raise fx.SettingsError(f"--clamp-x {args.clamp_x!r}: only {clamped.size} node on that line; a clamp needs "
                               f"an edge (nodes at x in {float(x.min()):.6g} .. {float(x.max()):.6g} m)")
    x_tip = float(x.max()) if abs(x.max() - x_clamp) >= abs(x.min() - x_clamp) else float(x.min())
    tip = edge_nodes(mesh, x=x_tip, tol=tol)
    # the body frame at the clamp's centre: the frame is the clamp
    origin = np.array([x_clamp, float(mesh.nodes[clamped, 1].mean())])
    mesh = fx.TriMesh(mesh.nodes - origin, mesh.triangles)
    height = float(np.ptp(mesh.nodes[:, 1]))
    sc = PlateClamped(abs(x_tip - x_clamp), height, 0, 0, material, args.modes, args.force)
    return sc, mesh, clamped, tip, {"length": sc.length, "height": height}


def plot_mode_shapes(mesh, shapes, freqs, path, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.tri import Triangulation
    X = np.asarray(mesh.nodes)
    extent = float(np.ptp(X, axis=0).max())
    fig, axes = plt.subplots(len(shapes), 1, figsize=(9, 2.0 * len(shapes)), squeeze=False)
    for ax, u, f, k in zip(axes[:, 0], shapes, freqs, range(len(shapes))):
        u = u * (0.15 * extent / max(float(np.abs(u).max()), 1e-300))
        ax.triplot(Triangulation(X[:, 0], X[:, 1], mesh.triangles), color="0.8", lw=0.3)
        tri = Triangulation(X[:, 0] + u[:, 0], X[:, 1] + u[:, 1], mesh.triangles)
        ax.tripcolor(tri, np.linalg.norm(u, axis=1), shading="gouraud", cmap="viridis")
        ax.set_aspect("equal")
        ax.set_title(f"bending mode {k + 1}: {f:.2f} Hz", fontsize=9)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    p = argparse.ArgumentParser(description="plate-clamped: bending frequencies and static tip deflection of a "
                                            "plate clamped along one edge (FNCF body, frame = clamp)",
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--mesh", default=None, help="your own meshio triangle mesh (default: the generated plate)")
    p.add_argument("--length-unit", default="m", choices=["m", "cm", "mm"], help="unit of --mesh and --clamp-x")
    p.add_argument("--clamp-x", type=float, default=None,
                   help="x of the clamped edge's node set, in the mesh unit (default: the mesh's smallest x)")
    p.add_argument("--length", type=float, default=0.3, help="generated plate: length [m]")
    p.add_argument("--height", type=float, default=0.01, help="generated plate: in-plane height [m]")
    p.add_argument("--ny", type=int, default=16, help="generated plate: cells across the height (even; "
                                                      "square cells along the length)")
    p.add_argument("--material", default="steel", help="preset (polyamide, steel, aluminium) or E,nu,rho,thickness "
                                                       "in Pa, 1, kg/m^3, m")
    p.add_argument("--thickness", type=float, default=0.01, help="out-of-plane thickness [m] (overrides the "
                                                                 "material's)")
    p.add_argument("--modes", type=int, default=12, help="fixed-interface modes of the FNCF body [1]")
    p.add_argument("--force", type=float, default=-10.0, help="transverse (y) force on the free end [N]")
    p.add_argument("--out", default="out/plate-clamped", help="output folder")
    args = p.parse_args(argv)

    out = check_output_dir(args.out)
    wall = time.perf_counter()
    sc, mesh, clamped, tip, geometry = build(args)
    model = clamped_modes(mesh, sc.material, clamped, sc.n_modes)
    mbs = plate_clamped_system(model, clamped, tip, (0.0, sc.tip_force))
    mbs.Assemble()
    body = mbs.plate["body"]

    # eigenfrequencies of the assembled, constrained system (about the unloaded initial state)
    values, vectors, eig_info = fs.ComputeODE2Eigenvalues(mbs, returnInfo=True)
    bending = bending_modes(mbs, body, vectors)
    if len(bending) < 3:
        raise fx.SettingsError(f"only {len(bending)} bending modes among the {sc.n_modes} modes; raise --modes")
    bending = bending[:3]
    freqs = np.sqrt(values) / (2 * np.pi)
    f_bend = freqs[bending]
    fe_omega2 = model.omega ** 2                      # the direct FE clamped eigen-solve of the same mesh

    # static tip deflection: the linear static solve of the assembled system
    static = fs.SolveStaticLinear(mbs)
    x_tip = mbs.markers[mbs.plate["tip_marker"]].position(mbs)
    w_tip = x_tip.value(static.q) - mbs.initial_value(x_tip)
    # the same tip force on the full FE model (no modal truncation): K_ff u = f
    import scipy.sparse.linalg as sla
    K = model.stiffness.tocsr()
    fixed = np.concatenate([2 * clamped, 2 * clamped + 1])
    free = np.setdiff1d(np.arange(K.shape[0]), fixed)
    weights = edge_weights(model.nodes, tip)
    f_full = np.zeros(K.shape[0])
    f_full[2 * tip + 1] = sc.tip_force * weights
    u_full = np.zeros(K.shape[0])
    u_full[free] = sla.spsolve(K[free][:, free].tocsc(), f_full[free])
    w_full = float(weights @ u_full[2 * tip + 1])

    mat, L, h, b = sc.material, geometry["length"], geometry["height"], sc.material.thickness
    I, A = b * h ** 3 / 12, b * h
    eb = euler_bernoulli_cantilever_hz(mat.E, I, mat.rho, A, L)
    timo = timoshenko_cantilever_hz(mat.E, mat.nu, mat.rho, b, h, L)
    w_eb, w_timo = cantilever_tip_deflection(sc.tip_force, mat.E, mat.nu, b, h, L)
    wall = time.perf_counter() - wall

    shapes = [nodal_displacements(mbs, body, vectors[:, k]) for k in bending]
    summary = {
        "scenario": "plate-clamped", "solver": "fncf", "form": mbs.form, "mesh_file": args.mesh,
        "mesh_nodes": int(model.n_nodes), "mesh_triangles": int(model.triangles.shape[0]),
        "clamped_nodes": int(len(clamped)), "tip_nodes": int(len(tip)), "modes": int(sc.n_modes),
        "length_m": L, "height_m": h, "thickness_m": b, "slenderness_L_over_h": L / h,
        "material": {"name": args.material, "E": mat.E, "nu": mat.nu, "rho": mat.rho},
        "tip_force_n": sc.tip_force,
        "bending_mode_indices": [int(k) for k in bending],
        "frequencies_hz": [float(f) for f in freqs],
        "bending_frequencies_hz": [float(f) for f in f_bend],
        "euler_bernoulli_hz": [float(f) for f in eb], "timoshenko_hz": [float(f) for f in timo],
        "bending_error_vs_euler_bernoulli": [float(v) for v in f_bend / eb - 1],
        "bending_error_vs_timoshenko": [float(v) for v in f_bend / timo - 1],
        "fe_clamped_frequencies_hz": [float(f) for f in model.frequencies_hz],
        "eigenvalues_vs_fe_max_abs_diff_over_max": float(np.max(np.abs(values - fe_omega2)) / fe_omega2.max()),
        "tip_deflection_m": float(w_tip[1]), "tip_axial_displacement_m": float(w_tip[0]),
        "tip_deflection_euler_bernoulli_m": w_eb, "tip_deflection_timoshenko_m": w_timo,
        "tip_deflection_fe_full_m": w_full,
        "tip_deflection_error_vs_euler_bernoulli": float(w_tip[1] / w_eb - 1),
        "tip_deflection_error_vs_timoshenko": float(w_tip[1] / w_timo - 1),
        "tip_deflection_modal_truncation_error": float(w_tip[1] / w_full - 1),
        "static_residual_relative": static.info["static_residual_relative"],
        "max_constraint_residual": static.info["constraint_residual"],
        "eigen_degrees_of_freedom": eig_info["degrees_of_freedom"],
        "reference_assumes": "a uniform rectangular strip along x, clamped at its end, plane stress",
        "wall_time_s": wall, "versions": versions(),
        "units": {"frequencies": "Hz", "errors": "relative (value / reference - 1)", "tip_force_n": "N",
                  "lengths": "m", "wall_time_s": "s"},
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    np.savez_compressed(out / "result.npz", frequencies_hz=freqs, eigenvalues=values, mode_shapes_q=vectors,
                        bending_mode_shapes=np.array(shapes), static_q=static.q, static_lam=static.lam,
                        tip_displacement=w_tip, nodes=model.nodes, triangles=model.triangles)
    plot_mode_shapes(mesh, shapes, f_bend, out / "modes.png",
                     f"plate-clamped: {model.n_nodes} nodes, {sc.n_modes} fixed-interface modes, frame = clamp")

    print(f"plate-clamped: {model.n_nodes} nodes, {model.triangles.shape[0]} triangles, L = {L:.4g} m, h = {h:.4g} m, "
          f"t = {b:.4g} m (L/h = {L / h:.3g}), {sc.n_modes} modes, {wall:.2f} s")
    print("  bending mode   FNCF [Hz]   Euler-Bernoulli   Timoshenko")
    for k in range(3):
        print(f"  {k + 1:12d} {f_bend[k]:11.3f} {eb[k]:11.3f} ({100 * (f_bend[k] / eb[k] - 1):+6.2f} %) "
              f"{timo[k]:10.3f} ({100 * (f_bend[k] / timo[k] - 1):+6.2f} %)")
    print(f"  FNCF eigenvalues vs the direct FE clamped eigen-solve: max |Δω²| / ω²_max = "
          f"{summary['eigenvalues_vs_fe_max_abs_diff_over_max']:.2e}")
    print(f"  tip deflection {1e3 * w_tip[1]:.5f} mm: Euler-Bernoulli {1e3 * w_eb:.5f} mm "
          f"({100 * (w_tip[1] / w_eb - 1):+.2f} %), Timoshenko {1e3 * w_timo:.5f} mm "
          f"({100 * (w_tip[1] / w_timo - 1):+.2f} %), full FE {1e3 * w_full:.5f} mm "
          f"(modal truncation {100 * (w_tip[1] / w_full - 1):+.4f} %)")
    print(f"  wrote summary.json, result.npz, modes.png in {out}")
    return summary


if __name__ == "__main__":
    try:
        main()
    except fx.FncfError as err:
        print(f"plate_clamped.py: error: {type(err).__name__}: {err}", file=sys.stderr)
        sys.exit(2)
