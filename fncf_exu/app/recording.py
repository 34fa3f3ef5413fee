"""rerun recordings of a run: energies, mode activity, probe deflection and the deformed rotor.

Series are sent in columns (``send_columns``, ~0.3 µs a row) after the run; the 2D scene is logged
at a settable rate of simulated time. Nothing here runs inside the time-step loop.
"""
import time

import numpy as np

TIMELINE = "sim_time"
ARROW_SCALE = 2e-3      # m per N for the contact force arrows


def boundary_loops(triangles):
    """Closed boundary loops of a triangle mesh, as node index arrays (first node repeated last)."""
    tri = np.asarray(triangles)
    edges = np.sort(tri[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    boundary = unique[counts == 1]
    neighbours = {}
    for i, j in boundary:
        neighbours.setdefault(int(i), []).append(int(j))
        neighbours.setdefault(int(j), []).append(int(i))
    loops, seen = [], set()
    for start in sorted(neighbours):
        if start in seen:
            continue
        loop, previous, node = [start], None, start
        seen.add(start)
        while True:
            nxt = [n for n in neighbours[node] if n != previous][0]
            if nxt == start:
                break
            loop.append(nxt)
            seen.add(nxt)
            previous, node = node, nxt
        loops.append(np.array(loop + [start]))
    return loops


def blueprint(n_modes, exaggeration=None):
    import rerun.blueprint as rrb
    scale = f"×{exaggeration:.3g}" if exaggeration else "exaggerated"
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(name=f"rotor (deformation {scale})", origin="scene"),
            rrb.Vertical(
                rrb.TimeSeriesView(name="probe deflection [m]", origin="probe"),
                rrb.TimeSeriesView(name="flexible energy [J]", origin="energy/flexible"),
                rrb.TimeSeriesView(name="active modes", origin="modes/active_count"),
                rrb.TimeSeriesView(name="energy per mode [J]", origin="energy/mode"),
                rrb.TimeSeriesView(name="active mask", origin="modes/active"),
            ),
            column_shares=[1, 1],
        ),
        collapse_panels=True,
    )


def write_recording(path, arrays, model, delta, angles, exaggeration=200.0, scene_rate=60.0, series_rate=2000.0,
                    application_id="fncf-exu", recording_id=None, drum=None, extra_series=None):
    """Write ``path`` (.rrd) from a run's arrays; returns the seconds spent.

    Per-mode energies are sampled at ``series_rate`` per second of simulated time (every step when
    the step is coarser); probe deflection, flexible energy and the constraint residual at every
    step; the active mask and count exactly, at their change points (held values); the rotor
    outline, from ``delta`` (N, m) and the frame ``angles`` (N,), at ``scene_rate``. ``drum`` (rotor-drum)
    = {"radius", "sphere_radius", "frames"}: the drum wall, the spheres and the contact force arrows
    are drawn at the DEM snapshots in ``frames``. ``extra_series``: {entity: (t, values)} logged as scalars.
    """
    import rerun as rr

    start = time.perf_counter()
    t = np.asarray(arrays["t"], dtype=float)
    m = arrays["mode_energy"].shape[1]
    rec = rr.RecordingStream(application_id, recording_id=recording_id)
    rec.save(str(path), default_blueprint=blueprint(m, exaggeration))

    stride = max(1, int(round(1.0 / (series_rate * (t[1] - t[0]))))) if t.size > 1 else 1

    def series(entity, values, rows=slice(None)):
        index = [rr.TimeColumn(TIMELINE, duration=t[rows])]
        rec.send_columns(entity, indexes=index, columns=rr.Scalars.columns(scalars=np.asarray(values, float)[rows]))

    active = np.asarray(arrays["active_modes"])
    changes = _change_points(active)
    for k in range(m):
        series(f"energy/mode/{k}", arrays["mode_energy"][:, k], slice(None, None, stride))
        series(f"modes/active/{k}", active[:, k].astype(float), changes)
    series("modes/active_count", arrays["n_active"], changes)
    series("energy/flexible", arrays["flexible_energy"])
    series("probe/x", arrays["probe_deflection"][:, 0])
    series("probe/y", arrays["probe_deflection"][:, 1])
    series("constraints/residual", arrays["constraint_residual"])
    for entity, (t_extra, values) in (extra_series or {}).items():     # e.g. the energy audit
        rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(t_extra, float))],
                         columns=rr.Scalars.columns(scalars=np.asarray(values, float)))

    if delta is None:
        rec.flush()
        return time.perf_counter() - start
    loops = boundary_loops(model.triangles)
    probe = arrays.get("probe_node")
    outline = np.concatenate(loops + ([np.array([int(probe)])] if probe is not None else []))
    modes = model.mode_vectors()[:, outline, :]          # (m, k, 2), outline nodes only
    frames = _frame_indices(t, scene_rate) if drum is None else [f["step"] for f in drum["frames"]]
    if drum is not None:
        by_step = {f["step"]: f for f in drum["frames"]}
        phi = np.linspace(0, 2 * np.pi, 257)
        rec.log("scene/drum", rr.LineStrips2D([drum["radius"] * np.column_stack([np.cos(phi), np.sin(phi)])],
                                              radii=0.001, colors=[120, 120, 120]), static=True)
    splits = np.cumsum([len(loop) for loop in loops])[:-1]
    for i in frames:
        c, s = np.cos(angles[i]), np.sin(angles[i])
        body = model.nodes[outline] + exaggeration * np.tensordot(delta[i], modes, axes=1)
        world = body @ np.array([[c, s], [-s, c]])
        rec.set_time(TIMELINE, duration=float(t[i]))
        strips = np.split(world[:splits[-1] + len(loops[-1]) if len(loops) > 1 else len(loops[0])], splits)
        rec.log("scene/rotor", rr.LineStrips2D(strips, radii=0.0004))
        if probe is not None:
            rec.log("scene/probe", rr.Points2D(world[-1:], radii=0.002))
        if drum is not None:
            frame = by_step[i]
            rec.log("scene/spheres", rr.Points2D(frame["spheres"], radii=drum["sphere_radius"], colors=[70, 110, 190]))
            rec.log("scene/contact_forces", rr.Arrows2D(origins=frame["points"], vectors=frame["forces"] * ARROW_SCALE,
                                                        colors=[220, 60, 40]))
    rec.flush()
    return time.perf_counter() - start


# ---- 3D bodies -------------------------------------------------------------------------------------------
def surface_of(model):
    """(vertices, faces) of a 3D model's drawn surface: the mesh nodes its triangles use, and the triangles
    renumbered onto them (interior nodes are not sent)."""
    tri = np.asarray(model.triangles, dtype=np.int64)
    if tri.ndim != 2 or tri.shape[0] == 0 or tri.shape[1] != 3:
        raise ValueError(f"model has no surface triangles to draw (triangles of shape {tri.shape})")
    vertices, faces = np.unique(tri, return_inverse=True)
    return vertices, faces.reshape(-1, 3).astype(np.uint32)


def auto_exaggeration_3d(model, deformation_max, fraction=0.1, cap=1e4):
    """Scale that draws the largest deformation at ``fraction`` of the body's extent (at most ``cap``)."""
    size = float(np.linalg.norm(np.ptp(model.nodes, axis=0)))
    if not deformation_max > 0:
        return 1.0
    return float(min(cap, fraction * size / deformation_max))


def _vertex_normals(x, faces):
    """Area-weighted vertex normals of a triangulated surface, x (n, 3)."""
    a, b, c = (x[faces[:, i]] for i in range(3))
    fn = np.cross(b - a, c - a)
    n = np.zeros_like(x)
    for i in range(3):
        np.add.at(n, faces[:, i], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def write_recording_3d(path, model, t, position, rotation, delta, series=None, exaggeration=None, frames=None,
                       application_id="fncf-exu", recording_id=None, entity="body"):
    """Write ``path`` (.rrd): a 3D body as its surface mesh over time, plus scalar series; returns
    (seconds spent, exaggeration used).

    The body at sample i is drawn as x = position[i] + rotation[i] (X + s Φ δ[i]) on the surface nodes of
    ``model.triangles`` (``rr.Mesh3D`` under ``entity``: triangles static, vertex positions, normals and colours
    sent in columns), coloured by the true deformation magnitude |Φ δ| (viridis, 0 to its maximum over the
    run; the range goes to ``{entity}/colour_scale_m``). ``t`` (N,), ``position`` (N, 3), ``rotation``
    (N, 3, 3), ``delta`` (N, m) in the modes of ``model``; ``frames``: indices to draw (default all).
    ``series`` = {entity path: (times (k,), values (k,) or (k, c))}: scalars, columns as ``/x``, ``/y``, ``/z``.
    ``exaggeration`` s: default :func:`auto_exaggeration_3d`.
    """
    import matplotlib
    import rerun as rr
    import rerun.blueprint as rrb

    start = time.perf_counter()
    t = np.asarray(t, dtype=float)
    frames = np.arange(t.size) if frames is None else np.asarray(frames, dtype=int)
    vertices, faces = surface_of(model)
    modes = model.mode_vectors()[:, vertices, :]                       # (m, v, 3)
    u = np.tensordot(np.asarray(delta, dtype=float)[frames], modes, axes=1)   # (F, v, 3) body frame
    magnitude = np.linalg.norm(u, axis=2)
    top = float(magnitude.max()) if magnitude.size else 0.0
    scale = auto_exaggeration_3d(model, top) if exaggeration is None else float(exaggeration)
    X = model.nodes[vertices]
    R = np.asarray(rotation, dtype=float)[frames]
    x = np.asarray(position, dtype=float)[frames][:, None, :] + np.einsum("fij,fvj->fvi", R, X + scale * u)
    normals = np.stack([_vertex_normals(xi, faces) for xi in x]) if x.size else x
    colours = (matplotlib.colormaps["viridis"](magnitude / (top if top > 0 else 1.0)) * 255).astype(np.uint8)

    rec = rr.RecordingStream(application_id, recording_id=recording_id)
    views = [rrb.Spatial3DView(name=f"body (deformation ×{scale:.3g}, colour |u| 0–{top:.3g} m)", origin=entity)]
    names = sorted(series or {})
    if names:
        views.append(rrb.Vertical(*[rrb.TimeSeriesView(name=n, origin=n) for n in names]))
    rec.save(str(path), default_blueprint=rrb.Blueprint(rrb.Horizontal(*views), collapse_panels=True))
    rec.log(entity, rr.Mesh3D.from_fields(triangle_indices=faces), static=True)
    n_frames, n_v = x.shape[0], vertices.size
    if n_frames:
        columns = rr.Mesh3D.columns(vertex_positions=x.reshape(-1, 3), vertex_normals=normals.reshape(-1, 3),
                                    vertex_colors=colours.reshape(-1, 4)).partition(np.full(n_frames, n_v))
        rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=t[frames])], columns=columns)
    rec.log(f"{entity}/colour_scale_m", rr.Scalars(top), static=True)
    for name in names:
        times, values = (np.asarray(a, dtype=float) for a in series[name])
        values = values[:, None] if values.ndim == 1 else values
        labels = [""] if values.shape[1] == 1 else ["/x", "/y", "/z"][:values.shape[1]] if values.shape[1] <= 3 \
            else [f"/{k}" for k in range(values.shape[1])]
        for k, label in enumerate(labels):
            rec.send_columns(name + label, indexes=[rr.TimeColumn(TIMELINE, duration=times)],
                             columns=rr.Scalars.columns(scalars=values[:, k]))
    rec.flush()
    return time.perf_counter() - start, scale


def read_mesh_frames(path, entity="body", positions=False):
    """(times [s], vertex counts per row, triangle count) of the ``Mesh3D`` logged under ``entity``;
    with ``positions``, also the vertex positions of every row ((v, 3) arrays, in time order)."""
    from rerun.chunk import RrdReader

    times, counts, n_tri, xyz = [], [], 0, []
    for chunk in RrdReader(str(path)).stream().to_chunks():
        if str(chunk.entity_path).lstrip("/") != entity:
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        tri = [n for n in names if n.endswith("triangle_indices")]
        if tri:
            n_tri = max(n_tri, max(len(r or []) for r in batch.column(tri[0]).to_pylist()))
        pos = [n for n in names if n.endswith("vertex_positions")]
        if pos and TIMELINE in names:
            tt = batch.column(TIMELINE).to_numpy()
            if np.issubdtype(tt.dtype, np.timedelta64):
                tt = tt.astype("timedelta64[ns]").astype(np.int64) * 1e-9
            times.append(np.asarray(tt, dtype=float))
            rows = batch.column(pos[0]).to_pylist()
            counts.append([len(r) for r in rows])
            xyz += [np.asarray(r, dtype=float).reshape(-1, 3) for r in rows]
    if not times:
        return (np.zeros(0), np.zeros(0, dtype=int), n_tri) + (([],) if positions else ())
    times, counts = np.concatenate(times), np.concatenate(counts).astype(int)
    order = np.argsort(times, kind="stable")
    out = times[order], counts[order], n_tri
    return out + ([xyz[i] for i in order],) if positions else out


def _change_points(values):
    """Row indices where any column changes, with the row before each change: a held signal."""
    n = values.shape[0]
    if n == 0:
        return np.array([], dtype=int)
    changed = np.flatnonzero(np.any(values[1:] != values[:-1], axis=1)) + 1
    return np.unique(np.concatenate([[0, n - 1], changed, changed - 1]))


def _frame_indices(t, rate):
    """Sample indices at ``rate`` frames per second of simulated time (always including the last)."""
    if t.size == 0:
        return np.array([], dtype=int)
    grid = np.arange(t[0], t[-1] + 0.5 / rate, 1.0 / rate)
    idx = np.unique(np.clip(np.searchsorted(t, grid), 0, t.size - 1))
    return np.union1d(idx, [t.size - 1])


def read_series(path):
    """{entity: (times [s], values)} of every scalar series in a recording, read back with rerun."""
    from rerun.chunk import RrdReader

    out = {}
    for chunk in RrdReader(str(path)).stream().to_chunks():
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if TIMELINE not in names or "Scalars:scalars" not in names:
            continue
        times = batch.column(TIMELINE).to_numpy()
        if np.issubdtype(times.dtype, np.timedelta64):
            times = times.astype("timedelta64[ns]").astype(np.int64) * 1e-9
        values = np.array([row[0] for row in batch.column("Scalars:scalars").to_pylist()], dtype=float)
        entity = str(chunk.entity_path).lstrip("/")
        if entity in out:
            times, values = np.concatenate([out[entity][0], times]), np.concatenate([out[entity][1], values])
        order = np.argsort(times, kind="stable")
        out[entity] = (times[order], values[order])
    return out


def count_entities(path, prefix):
    """Number of logged rows under an entity prefix (e.g. the scene frames)."""
    from rerun.chunk import RrdReader
    return sum(chunk.num_rows for chunk in RrdReader(str(path)).stream().to_chunks()
               if str(chunk.entity_path).lstrip("/").startswith(prefix))


def write_multibody_recording(path, t, series, outlines=None, scene_rate=60.0, application_id="fncf-exu",
                              recording_id=None):
    """A multibody run's recording: every sensor component as a time series (``series``: name -> (N,) or
    (N, k)) and, when given, the deformed bodies' outlines (``outlines``: name -> (N, n_points, 2) world
    positions with a list of loop lengths) at ``scene_rate``. Returns the seconds spent."""
    import rerun as rr

    start = time.perf_counter()
    t = np.asarray(t, dtype=float)
    rec = rr.RecordingStream(application_id, recording_id=recording_id)
    rec.save(str(path))
    index = [rr.TimeColumn(TIMELINE, duration=t)]
    for name, values in series.items():
        values = np.asarray(values, dtype=float).reshape(t.size, -1)
        for k in range(values.shape[1]):
            entity = f"sensors/{name}" + (f"/{'xyz'[k] if values.shape[1] <= 3 else k}" if values.shape[1] > 1 else "")
            rec.send_columns(entity, indexes=index, columns=rr.Scalars.columns(scalars=values[:, k]))
    for name, (points, loop_lengths) in (outlines or {}).items():
        splits = np.cumsum(loop_lengths)[:-1]
        for i in _frame_indices(t, scene_rate):
            rec.set_time(TIMELINE, duration=float(t[i]))
            rec.log(f"scene/{name}", rr.LineStrips2D(np.split(points[i], splits), radii=0.0004))
    rec.flush()
    return time.perf_counter() - start
