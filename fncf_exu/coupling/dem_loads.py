"""rotor-drum loads: the pymunk drum run once over the structural time grid, its rotor contact forces
averaged per structural step and mapped onto the FE boundary nodes (SPEC §6).

The coupling is one-way (the rotor's deformation, ~0.3 mm, is not fed back into the DEM geometry;
the spheres are 10 mm in radius), so the whole contact history can be computed before the
structure runs, stored in ``contact_force.npz`` and replayed to any solver.
"""
import time
from dataclasses import dataclass

import numpy as np

from fncf_exu.errors import SettingsError
from fncf_exu.coupling.contact_mapping import ContactMapper


@dataclass
class ContactHistory:
    """Per structural step i (ending at t[i]): averaged rotor contact loads."""
    t: np.ndarray                 # (N,)
    force: np.ndarray             # (N, 2) total contact force on the rotor, world frame [N]
    moment: np.ndarray            # (N,) its moment about the rotor's reference point [N m]
    n_contacts: np.ndarray        # (N,) mean number of rotor contacts per DEM step
    nodes: np.ndarray             # (k,) boundary nodes that carry load
    nodal_forces: np.ndarray      # (N, k, 2) body-frame nodal forces
    force_body: np.ndarray        # (N, 2) total contact force in the body frame (conservation check)
    dem_wall_time_s: float = 0.0
    coupling_wall_time_s: float = 0.0
    dem_steps: int = 0
    mapped_steps: int = 0         # DEM steps that had rotor contacts (the others skip the mapping)

    def save(self, path):
        np.savez_compressed(path, t=self.t, force=self.force, moment=self.moment, n_contacts=self.n_contacts,
                            nodes=self.nodes, nodal_forces=self.nodal_forces, force_body=self.force_body)

    @classmethod
    def load(cls, path):
        data = np.load(path)
        return cls(**{k: data[k] for k in ("t", "force", "moment", "n_contacts", "nodes", "nodal_forces",
                                           "force_body")})


def substeps(dt, dem_dt):
    """DEM steps per structural step; the structural step must be a whole number of DEM steps."""
    for name, value in (("dt", dt), ("dem_dt", dem_dt)):
        if not (np.isfinite(value) and value > 0):
            raise SettingsError(f"{name} must be finite and > 0, got {value!r}")
    n = int(round(dt / dem_dt))
    if n < 1 or abs(n * dem_dt - dt) > 1e-9 * dt:
        raise SettingsError(f"dt={dt!r} must be a whole multiple of dem_dt={dem_dt!r} (sub-cycling)")
    return n


def contact_history(dem, mesh, dt, t_end, progress=None, frame_rate=None, frames=None):
    """Run ``dem`` (a :class:`fncf_exu.rotor.drum.DrumDEM`) to ``t_end`` and return the :class:`ContactHistory`
    on the structural grid dt, 2 dt, …; DEM steps without rotor contact skip the mapping.

    With ``frame_rate`` and a list ``frames``, scene snapshots (t, step index, sphere positions, rotor
    angle, world contact points and forces) are appended at that rate of simulated time."""
    n_sub = substeps(dt, dem.settings.dem_dt)
    n_steps = int(round(t_end / dt))
    mapper = ContactMapper(mesh.nodes, mesh.boundary_edges())
    boundary = mapper.boundary_nodes
    slot = np.full(mesh.n_nodes, -1)
    slot[boundary] = np.arange(boundary.size)
    dem_time = coupling_time = 0.0
    # collect the contacts of the run (cheap appends), then map them all in one vectorised pass
    steps, angles, points, impulses = [], [], [], []
    counts = np.zeros(n_steps)
    mapped = 0
    report_every = max(1, n_steps // 20)
    next_frame = 0.0
    for i in range(n_steps):
        for _ in range(n_sub):
            angle = dem.rotor_angle()                       # contacts are found at the step's start
            start = time.perf_counter()
            step = dem.step()
            middle = time.perf_counter()
            dem_time += middle - start
            if step.n_rotor_contacts == 0:
                continue
            mapped += 1
            steps.append(np.full(step.n_rotor_contacts, i))
            angles.append(np.full(step.n_rotor_contacts, angle))
            points.append(step.rotor_points)
            impulses.append(step.rotor_impulses)
            counts[i] += step.n_rotor_contacts / n_sub
            coupling_time += time.perf_counter() - middle
        if frames is not None and frame_rate and (i + 1) * dt >= next_frame - 1e-12:
            positions = dem.sphere_states()[0]
            pts = step.rotor_points if step.n_rotor_contacts else np.zeros((0, 2))
            fw = step.rotor_impulses / dem.settings.dem_dt if step.n_rotor_contacts else np.zeros((0, 2))
            frames.append({"t": (i + 1) * dt, "step": i, "spheres": positions.copy(), "angle": dem.rotor_angle(),
                           "points": pts.copy(), "forces": fw.copy()})
            next_frame += 1.0 / frame_rate
        if progress and (i + 1) % report_every == 0:
            progress(i + 1, n_steps, (i + 1) * dt, dem_time + coupling_time)

    start = time.perf_counter()
    nodal = np.zeros((n_steps, boundary.size, 2))
    force = np.zeros((n_steps, 2))
    force_body = np.zeros((n_steps, 2))
    moment = np.zeros(n_steps)
    if steps:
        step_of = np.concatenate(steps)
        angle = np.concatenate(angles)
        p_world = np.concatenate(points)
        f_world = np.concatenate(impulses) / (dem.settings.dem_dt * n_sub)    # averaged over the step
        c, s = np.cos(angle), np.sin(angle)
        p_body = np.column_stack([c * p_world[:, 0] + s * p_world[:, 1], -s * p_world[:, 0] + c * p_world[:, 1]])
        f_body = np.column_stack([c * f_world[:, 0] + s * f_world[:, 1], -s * f_world[:, 0] + c * f_world[:, 1]])
        nodes, nodal_forces = mapper.map(p_body, f_body)
        np.add.at(nodal, (np.concatenate([step_of, step_of]), slot[nodes]), nodal_forces)
        np.add.at(force, step_of, f_world)
        np.add.at(force_body, step_of, f_body)
        np.add.at(moment, step_of, p_world[:, 0] * f_world[:, 1] - p_world[:, 1] * f_world[:, 0])
    coupling_time += time.perf_counter() - start
    used = np.flatnonzero(np.any(nodal != 0.0, axis=(0, 2)))
    return ContactHistory(t=dt * np.arange(1, n_steps + 1), force=force, moment=moment, n_contacts=counts,
                          nodes=boundary[used], nodal_forces=nodal[:, used], force_body=force_body,
                          dem_wall_time_s=dem_time, coupling_wall_time_s=coupling_time, dem_steps=n_steps * n_sub,
                          mapped_steps=mapped)


def replay_loads(history):
    """The history as one body-frame NodalLoad per (node, axis) with step-wise constant magnitude, for
    solvers that take loads as functions of time (Exudyn's FFRF body)."""
    from fncf_exu.items.nodal_load import NodalLoad
    t = history.t
    dt = t[0]

    def magnitude(node_slot, axis):
        values = history.nodal_forces[:, node_slot, axis]

        def f(time_):
            i = min(max(int(np.ceil(time_ / dt - 1e-6)) - 1, 0), t.size - 1)
            return float(values[i])
        return f

    loads = []
    for k, node in enumerate(history.nodes):
        for axis in range(2):
            if np.any(history.nodal_forces[:, k, axis] != 0.0):
                direction = np.eye(2)[axis]
                loads.append(NodalLoad([int(node)], [1.0], direction, magnitude(k, axis)))
    return loads
