"""Your own body: a meshio triangle mesh → free-free modes → FNCF body → support and load → results.

    python scenarios/own_mesh.py MESH [--length-unit m|cm|mm] [--material steel | E,nu,rho,thickness]
                                 [--modes 20] [--pin X,Y] [--spin RPM] [--load X,Y,FX,FY[,FREQ]]
                                 [--dt 1e-4] [--t-end 0.2] [--out out/own_mesh]

Support: the body's frame is pinned at the point ``--pin`` (mesh coordinates, default the mesh origin) and
its angle is prescribed (at rest, or spun up to ``--spin`` rpm between 0.2 and 0.3 s, as the rotor); the
body deforms in its free-free modes about that frame (the FNCF body has no nodal clamps). Load: a
body-frame force (FX, FY) [N] on the mesh node nearest (X, Y), constant from t = 0, or F·½(1 − cos 2π FREQ t)
with FREQ [Hz]; that node is the probe. Writes, like ``fncf-exu run``: ``modes.npz``, ``modes.png``,
``result.npz``, ``summary.json`` (with units), ``deflection.png`` and ``recording.rrd``.
"""
import argparse
import json
import sys
import time

import numpy as np

import fncf_exu as fx
from fncf_exu.app.cli import read_mesh_warning
from fncf_exu.fem.mesh import LENGTH_UNITS
from fncf_exu.app.run import SUMMARY_UNITS, _exaggeration, check_output_dir, parse_material, versions, write_outputs


def _numbers(text, counts, name):
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) not in counts:
        raise fx.SettingsError(f"--{name} {text!r}: expected {' or '.join(map(str, counts))} comma-separated numbers")
    return values


class ConstantForce:
    def __init__(self, value):
        self.value = float(value)

    def __call__(self, t):
        return self.value


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("mesh", help="a meshio-readable planar triangle mesh")
    p.add_argument("--length-unit", default="m", choices=["m", "cm", "mm"], help="unit of the mesh coordinates")
    p.add_argument("--material", default="steel", help="preset (polyamide, steel, aluminium) or "
                                                       "E,nu,rho,thickness in Pa, 1, kg/m^3, m")
    p.add_argument("--modes", type=int, default=20, help="free-free modes kept [1]")
    p.add_argument("--pin", default="0,0", help="X,Y of the frame's pinned point, in the mesh's length unit")
    p.add_argument("--spin", type=float, default=0.0, help="spin the frame up to this speed [rpm]")
    p.add_argument("--load", default=None, help="X,Y,FX,FY[,FREQ]: point (mesh unit), force [N], frequency [Hz]; "
                                                "default: 1 N along y at the node farthest from the pin")
    p.add_argument("--dt", type=float, default=1e-4, help="time step [s]")
    p.add_argument("--t-end", type=float, default=0.2, help="end time [s]")
    p.add_argument("--out", default="out/own_mesh", help="output folder")
    p.add_argument("--no-rerun", action="store_true", help="do not write recording.rrd")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    args = p.parse_args(argv)

    out = check_output_dir(args.out)
    unit = LENGTH_UNITS[args.length_unit]
    mesh = read_mesh_warning(args.mesh, args.length_unit, prog="own_mesh.py")
    pin = np.array(_numbers(args.pin, (2,), "pin")) * unit
    mesh = fx.TriMesh(mesh.nodes - pin, mesh.triangles)      # the frame is pinned at the mesh origin
    material = parse_material(args.material)
    start = time.perf_counter()
    model = fx.free_free_modes(mesh, material, n_modes=args.modes)
    setup = time.perf_counter() - start
    from fncf_exu.fem.modal import save_modes_npz
    from fncf_exu.app.plots import plot_modes
    save_modes_npz(model, out / "modes.npz")
    plot_modes(model, out / "modes.png")

    if args.load is None:
        node = int(np.argmax(np.linalg.norm(mesh.nodes, axis=1)))
        force, frequency = np.array([0.0, 1.0]), None
    else:
        values = _numbers(args.load, (4, 5), "load")
        point = np.array(values[:2]) * unit - pin
        node = int(np.argmin(np.linalg.norm(mesh.nodes - point, axis=1)))
        force, frequency = np.array(values[2:4]), (values[4] if len(values) == 5 else None)
    magnitude = float(np.linalg.norm(force))
    if magnitude == 0:
        raise fx.LoadError("--load: the force (FX, FY) is zero")
    shape = fx.CyclicForce(magnitude, frequency, 0) if frequency else ConstantForce(magnitude)
    drive = fx.RotorDrive(omega_max=args.spin * 2 * np.pi / 60)

    mbs = fx.MainSystem()
    body = mbs.AddObject(fx.ObjectFNCF(model, form="auto"))
    mbs.AddConstraint(fx.PinnedReference(body))
    mbs.AddConstraint(fx.PrescribedRotation(drive, body))
    mbs.AddLoad(fx.LoadBodyNodal(fx.NodalLoad([node], [1.0], force, shape), body))
    probe = mbs.AddSensor(fx.SensorNodeDeflection(node, body))
    mbs.Assemble()
    result = fx.SolveDynamic(mbs, fx.time_step_settings(args.dt, args.t_end), progress=None if args.quiet else fx.print_progress)
    a = result.arrays()
    arrays = {"t": a["t"], "probe_deflection": a["sensor_values"][:, probe], "n_active": a["n_active"],
              "active_modes": a["active_modes"], "mode_energy": a["mode_energy"],
              "flexible_energy": a["flexible_energy"], "constraint_residual": a["constraint_residual"]}
    deflection_max = float(np.max(np.linalg.norm(arrays["probe_deflection"], axis=1)))
    radius = float(np.max(np.linalg.norm(mesh.nodes, axis=1)))
    exaggeration, _ = _exaggeration(None, deflection_max, radius)
    summary = {
        "scenario": "own-mesh", "mesh_file": str(args.mesh), "length_unit": args.length_unit,
        "solver": "fncf", "form": mbs.form, "basis": "fixed", "modes": model.n_modes, "dt_s": args.dt,
        "t_end_s": args.t_end, "steps": int(a["t"].size), "mesh_nodes": int(model.n_nodes),
        "mesh_triangles": int(model.triangles.shape[0]),
        "mesh_extent_m": [float(v) for v in np.ptp(mesh.nodes, axis=0)],
        "material": {"name": args.material, "E": material.E, "nu": material.nu, "rho": material.rho,
                     "thickness": material.thickness},
        "wall_time_s": float(result.info["wall_time_s"]), "setup_time_s": setup,
        "newton_iterations": int(result.info["newton_iterations"]),
        "factorizations": int(result.info["factorizations"]),
        "max_constraint_residual": float(np.max(arrays["constraint_residual"])),
        "mean_active_modes": float(np.mean(arrays["n_active"])), "probe_node": node,
        "probe_deflection_max_m": deflection_max, "spectral_radius": 0.9,
        "frequencies_hz_first": [float(f) for f in model.frequencies_hz[:3]],
        "scene_exaggeration": exaggeration, "completed": True, "versions": versions(),
    }
    summary["units"] = {k: v for k, v in {**SUMMARY_UNITS, "mesh_extent_m": "m"}.items() if k in summary}
    write_outputs(out, arrays, summary)
    if not args.no_rerun:
        from fncf_exu.app.recording import write_recording
        angles = np.array([drive.angle(t) for t in arrays["t"]])
        summary["recording_time_s"] = write_recording(out / "recording.rrd", {**arrays, "probe_node": node}, model,
                                                      result.delta[:result.completed], angles,
                                                      exaggeration=exaggeration, recording_id="own-mesh")
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
    freqs = ", ".join(f"{f:.1f}" for f in model.frequencies_hz[:6])
    print(f"{model.n_nodes} nodes, {model.triangles.shape[0]} triangles, extent "
          f"{summary['mesh_extent_m'][0]:.4g} m × {summary['mesh_extent_m'][1]:.4g} m; first frequencies [Hz]: {freqs}")
    print(f"max |deflection| of node {node} = {1e3 * deflection_max:.4g} mm; wrote modes.npz, modes.png, result.npz, "
          f"summary.json, deflection.png{'' if args.no_rerun else ', recording.rrd'} in {out}")
    return model, result, summary


if __name__ == "__main__":
    try:
        main()
    except fx.FncfError as err:
        print(f"own_mesh.py: error: {type(err).__name__}: {err}", file=sys.stderr)
        sys.exit(2)
