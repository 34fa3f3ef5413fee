"""plate-clamped (SPEC §11): a plate clamped along one edge's node set, a force on the opposite edge.

The FNCF body's modes are computed with the clamped node set held (fixed-interface modes, Φ = 0 there), and
its frame is joined rigidly to ground. The clamped nodes then sit at t + A X_p = X_p: the body frame *is*
the clamp, and the FNCF body reproduces the clamped FE structure exactly in the span of its modes (the
linearised FNCF eigenvalues are the FE clamped eigenvalues to round-off).

The geometry, mesh and node sets live here, for the scenario script, the tests and a user's own mesh.
"""
from dataclasses import dataclass

import numpy as np

from fncf_exu.errors import SettingsError
from fncf_exu.fem.modal import Material, clamped_modes
from fncf_exu.fem.shapes import edge_nodes, rectangle_mesh

# steel (the project's preset E, ν, ρ) with a 10 mm out-of-plane thickness
STEEL_PLATE = Material(E=210e9, nu=0.30, rho=7850.0, thickness=0.010)


@dataclass(frozen=True)
class PlateClamped:
    """A strip [0, length] × [−height/2, height/2] clamped at x = 0, a transverse force ``tip_force`` [N]
    (along y) on its free end x = length, spread over the end's node set.

    The default L/h = 30 keeps the shear correction of the third bending frequency at 1.4 % (Timoshenko),
    so a converged plane-stress solution lies within 3 % of Euler–Bernoulli for the first three bending
    modes (at L/h = 15 the third would be 4.9 % below it whatever the mesh). ``nx = 30·ny`` gives square
    cells; linear triangles need ny ≳ 8 across the height to be within 2 % (they are stiff in bending).
    """
    length: float = 0.3
    height: float = 0.01
    nx: int = 480
    ny: int = 16
    material: Material = STEEL_PLATE
    n_modes: int = 12
    tip_force: float = -10.0

    def mesh(self):
        return rectangle_mesh(self.length, self.height, self.nx, self.ny, origin=(0.0, -0.5 * self.height),
                              pattern="alternate")

    def clamped_nodes(self, mesh):
        return edge_nodes(mesh, x=0.0)

    def tip_nodes(self, mesh):
        return edge_nodes(mesh, x=self.length)

    def model(self, mesh=None):
        mesh = self.mesh() if mesh is None else mesh
        return clamped_modes(mesh, self.material, self.clamped_nodes(mesh), self.n_modes)


def edge_weights(nodes, node_set):
    """Weights of a uniform traction on a straight edge of P1 elements (half the adjacent segment lengths,
    normalised: Σ w = 1), for the nodes ``node_set`` ordered along the edge. A single node gets weight 1."""
    node_set = np.asarray(node_set, dtype=int)
    if node_set.size == 1:
        return np.ones(1)
    p = np.asarray(nodes, dtype=float)[node_set]
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    w = np.zeros(node_set.size)
    w[:-1] += 0.5 * seg
    w[1:] += 0.5 * seg
    return w / w.sum()


def plate_clamped_system(model, clamped_nodes, tip_nodes, tip_force, form="auto", **body_options):
    """mbs of plate-clamped: the FNCF body of ``model`` (its modes must vanish at ``clamped_nodes``), its
    frame joined to ground by a ``RigidJoint`` (``MarkerBodyRigid`` at the frame origin on both), a
    ``LoadForceVector`` ``tip_force`` (global, 2 values [N]) on the ``MarkerSuperElementPosition`` of the
    node set ``tip_nodes`` with uniform-traction weights (a force on a single node of a 2D continuum has a
    logarithmically singular displacement there).

    Sensor names: ``tip_displacement`` (the tip marker's global displacement, work-conjugate to the force).
    ``mbs.plate`` holds the item numbers (body, ground, joint, tip marker, load).
    """
    from fncf_exu import system as fs
    from fncf_exu.items.joint_rigid import RigidJoint
    from fncf_exu.items.load_force_vector import LoadForceVector
    from fncf_exu.items.markers import MarkerBodyRigid, MarkerSuperElementPosition
    from fncf_exu.items.sensors import SensorMarker

    clamped = np.asarray(clamped_nodes, dtype=int)
    d = model.dim
    at_clamp = model.Phi.reshape(model.n_nodes, d, model.n_modes)[clamped]
    if np.any(at_clamp != 0.0):
        raise SettingsError(f"the modes of this model do not vanish at the clamped nodes (max |φ| there "
                            f"{float(np.abs(at_clamp).max()):.3g}): a rigid frame joint clamps the edge only with "
                            f"fixed-interface modes (fncf_exu.fem.modal.clamped_modes)")
    mbs = fs.MainSystem()
    plate = mbs.AddObject(fs.ObjectFNCF(model, form, **body_options))
    ground = mbs.AddObject(fs.ObjectGround())
    frame_ground = mbs.AddMarker(MarkerBodyRigid(ground, (0.0, 0.0)))
    frame_plate = mbs.AddMarker(MarkerBodyRigid(plate, (0.0, 0.0)))
    joint = mbs.AddObject(RigidJoint((frame_ground, frame_plate)))
    tip = mbs.AddMarker(MarkerSuperElementPosition(plate, tuple(int(n) for n in tip_nodes),
                                                   tuple(edge_weights(model.nodes, tip_nodes))))
    load = mbs.AddLoad(LoadForceVector(tip, tuple(float(f) for f in tip_force)))
    mbs.sensor_names = {"tip_displacement": mbs.AddSensor(SensorMarker(tip, "Displacement"))}
    for name, number in mbs.sensor_names.items():
        mbs.sensors[number].name = name
    mbs.plate = {"body": plate, "ground": ground, "joint": joint, "tip_marker": tip, "load": load}
    return mbs


def nodal_displacements(mbs, body, dq):
    """(n, d) nodal displacements of FNCF body ``body`` for a change ``dq`` of the system coordinates about
    the initial state (frame motion included: x_p = B_p q is linear in q)."""
    mbs._require_assembled()
    obj = mbs.objects[body]
    idx = mbs.coordinate_index(body)
    B = obj.body.B
    return (B @ np.asarray(dq)[idx]).reshape(obj.body.n, obj.body.d)


def bending_modes(mbs, body, vectors, axis=0):
    """Indices of the columns of ``vectors`` (mode shapes in q) whose nodal motion is mainly transverse to
    the strip's ``axis`` (0: along x), in order."""
    out = []
    for k in range(vectors.shape[1]):
        u = nodal_displacements(mbs, body, vectors[:, k])
        if np.sum(u[:, 1 - axis] ** 2) > np.sum(u[:, axis] ** 2):
            out.append(k)
    return out
