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
                    application_id="fncf-exu", recording_id=None, drum=None):
    """Write ``path`` (.rrd) from a run's arrays; returns the seconds spent.

    Per-mode energies are sampled at ``series_rate`` per second of simulated time (every step when
    the step is coarser); probe deflection, flexible energy and the constraint residual at every
    step; the active mask and count exactly, at their change points (held values); the rotor
    outline, from ``delta`` (N, m) and the frame ``angles`` (N,), at ``scene_rate``. ``drum`` (rotor-drum)
    = {"radius", "sphere_radius", "frames"}: the drum wall, the spheres and the contact force arrows
    are drawn at the DEM snapshots in ``frames``.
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
