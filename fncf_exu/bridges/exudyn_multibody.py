"""Exudyn FFRF twins of the multibody scenarios (SPEC §11), built from the same ``ModalModel``.

The flexible body is Exudyn's ``ObjectFFRFreducedOrder`` (C++ FFRF terms), filled through
``FEMinterface`` with the 2D modes embedded at z = 0 (:func:`fncf_exu.bridges.exudyn.ffrf_interface`),
rigid-body node ``NodeRigidBodyRxyz``. Exudyn items used, and why:

- joints on an end's edge node set: ``MarkerSuperElementPosition`` (uniform weights, x̄ = Σ wᵢ xᵢ,
  the node-set marker of SPEC §11) + ``RevoluteJoint2D`` (constrains global x, y of two Position
  markers). ``MarkerSuperElementRigid`` + ``GenericJoint`` is NOT usable here: an edge node set lies
  on one line, and Exudyn's rigid super-element marker needs nodes that are not collinear to define
  a rotation (its documentation says so);
- planar motion of the 3D FFRF body: ``CoordinateConstraint`` on the rigid-body node's z, rot_x and
  rot_y (the 2D modes have zero z rows, so the whole body then stays in z = 0);
- gravity: ``AddObjectFFRFreducedOrder(gravity=…)``, i.e. ``MarkerBodyMass`` +
  ``LoadMassProportional`` on the FFRF body (Exudyn includes the modal part of the mass-proportional
  load);
- the crank: ``ObjectRigidBody2D`` whose reference point is the pivot (``centerOfMass`` = r/2,
  ``inertia`` about the pivot), pivot held by ``CoordinateConstraint`` on x, y, angle prescribed by a
  ``CoordinateConstraint`` with ``offsetUserFunction`` / ``offsetUserFunction_t``;
- the slider: ``ObjectMassPoint2D``; its prismatic joint along x is a ``CoordinateConstraint`` on y
  (a point mass has no orientation, so nothing else is to be constrained);
- sensors: ``SensorSuperElement`` (``DisplacementLocal``: body-frame displacement relative to the
  FFRF frame; ``Position``: global), ``SensorObject`` (``Force``: joint reaction), ``SensorNode``
  (rigid-body and modal coordinates and velocities, from which the energies are computed with the
  FE mass: Exudyn has no energy output for ``ObjectFFRFreducedOrder``).
"""
import time

import numpy as np

from fncf_exu.bridges.exudyn import (_exudyn_settings, _newton_counts, _solve, ffrf_interface)
from fncf_exu.errors import SettingsError, SolverDivergenceError
from fncf_exu.fem.shapes import uniform_weights
from fncf_exu.multibody_scenarios import PendulumFlexible, SliderCrankFlexible


def _check(dt, t_end, spectral_radius, newton_relative_tolerance):
    from fncf_exu.bridges.exudyn import check_run
    return check_run(dt, t_end, spectral_radius, newton_relative_tolerance)


def _add_ffrf_body(exu, eii, mbs, model, position, gravity):
    """FFRF body at ``position`` (frame aligned with global), held in the plane z = 0."""
    cms = ffrf_interface(model)
    body = cms.AddObjectFFRFreducedOrder(mbs, positionRef=[position[0], position[1], 0.0],
                                         initialVelocity=[0.0, 0.0, 0.0],
                                         rotationMatrixRef=np.eye(3),
                                         initialAngularVelocity=[0.0, 0.0, 0.0],
                                         gravity=list(gravity))
    ground = mbs.AddNode(eii.NodePointGround(referenceCoordinates=[0.0, 0.0, 0.0]))
    m_ground = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=ground, coordinate=0))
    for coordinate in (2, 3, 4):              # z, rot_x, rot_y of the Rxyz node
        m_node = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=body['nRigidBody'],
                                                        coordinate=coordinate))
        mbs.AddObject(eii.CoordinateConstraint(markerNumbers=[m_ground, m_node]))
    return body, m_ground


def _node_set_marker(eii, mbs, o_ffrf, nodes):
    nodes = np.asarray(nodes, dtype=int)
    return mbs.AddMarker(eii.MarkerSuperElementPosition(
        bodyNumber=o_ffrf, meshNodeNumbers=nodes.tolist(),
        weightingFactors=uniform_weights(nodes).tolist()))


def _sensor(eii, mbs, item, **kw):
    return mbs.AddSensor(item(storeInternal=True, writeToFile=False, **kw))


def _ffrf_state_sensors(exu, eii, mbs, body):
    out = {}
    for key, node in (('rigid', body['nRigidBody']), ('modal', body['nGenericODE2'])):
        out[key] = _sensor(eii, mbs, eii.SensorNode, nodeNumber=node,
                           outputVariableType=exu.OutputVariableType.Coordinates)
        out[key + '_t'] = _sensor(eii, mbs, eii.SensorNode, nodeNumber=node,
                                  outputVariableType=exu.OutputVariableType.Coordinates_t)
    return out


def _stored(mbs, sensors, steps, dt):
    """Sensor data at exactly t = dt, ..., steps·dt (Exudyn also stores t = 0)."""
    t_grid = dt * np.arange(1, steps + 1)
    out = {}
    for key, sensor in sensors.items():
        data = np.asarray(mbs.GetSensorStoredData(sensor))
        keep = np.searchsorted(data[:, 0], t_grid - 0.25 * dt)
        if keep.max() >= data.shape[0] or not np.allclose(data[keep, 0], t_grid, rtol=0,
                                                          atol=1e-6 * dt):
            raise SolverDivergenceError(f"Exudyn sensor {key!r} times do not match the step grid "
                                        f"({data.shape[0]} samples for {steps} steps)")
        out[key] = data[keep, 1:]
    return t_grid, out


def ffrf_energies(model, position_ref, rigid, rigid_t, modal, modal_t, gravity=(0.0, 0.0)):
    """Kinetic, strain and gravity potential energy of a planar FFRF state history (N rows).

    rigid/rigid_t: (N, 6) Rxyz node coordinates (relative to ``position_ref``) and their rates,
    with rot_x = rot_y = 0; modal/modal_t: (N, m). Kinetic energy ½ wᵀ M_FE w with the body-frame
    nodal velocities w = Aᵀ ṙ + θ̇ S (X + Φ q) + Φ q̇ (rotation invariant); potential −Σ mᵢ g·xᵢ with
    the nodal masses of the consistent FE mass (its row sums).
    """
    n = model.n_nodes
    theta, theta_t = rigid[:, 5], rigid_t[:, 5]
    c, s = np.cos(theta), np.sin(theta)
    u = (modal @ model.Phi.T).reshape(-1, n, 2)
    u_t = (modal_t @ model.Phi.T).reshape(-1, n, 2)
    x = model.nodes[None] + u                                  # body frame
    vx, vy = rigid_t[:, 0], rigid_t[:, 1]
    wx = (c * vx + s * vy)[:, None] - theta_t[:, None] * x[..., 1] + u_t[..., 0]
    wy = (-s * vx + c * vy)[:, None] + theta_t[:, None] * x[..., 0] + u_t[..., 1]
    w = np.stack([wx, wy], axis=-1).reshape(-1, 2 * n)
    kinetic = 0.5 * np.einsum('ij,ij->i', w, (model.mass @ w.T).T)
    strain = 0.5 * np.sum((model.omega * modal) ** 2, axis=1)
    m_nodal = np.asarray(model.mass @ np.tile([1.0, 0.0], n))[0::2]   # = y row sums too
    gx = np.asarray([position_ref[0], position_ref[1]], dtype=float)
    X = gx[0] + rigid[:, 0:1] + c[:, None] * x[..., 0] - s[:, None] * x[..., 1]
    Y = gx[1] + rigid[:, 1:2] + s[:, None] * x[..., 0] + c[:, None] * x[..., 1]
    potential = -(gravity[0] * (X @ m_nodal) + gravity[1] * (Y @ m_nodal))
    return kinetic, strain, potential


def run_pendulum_flexible_ffrf(model, scenario=PendulumFlexible(), dt=1e-4, t_end=None,
                               spectral_radius=1.0, newton_relative_tolerance=1e-10,
                               verbose=False):
    """pendulum-flexible in Exudyn: ``model`` (the scenario's beam modes) hinged to ground at the
    left edge node set by a ``RevoluteJoint2D``, released from horizontal at rest under gravity −y.

    Returns a dict of arrays on t = dt, ..., t_end: 'tip_deflection' (N, 2) body-frame displacement
    of the tip node, 'tip_position' (N, 2) global, 'hinge_reaction' (N, 2) joint force,
    'rotation_angle' (N,), 'modal_coordinates' (N, m), 'kinetic_energy', 'strain_energy',
    'potential_energy', 'total_energy' (N,) with 'initial_energy' (t = 0) and
    'released_potential_energy' (rigid straight beam from horizontal to vertical); plus
    'wall_time_s' (SolveDynamic), 'setup_time_s', 'newton_iterations', 'jacobian_updates', 'steps'.
    """
    t_end = scenario.t_end if t_end is None else t_end
    steps = _check(dt, t_end, spectral_radius, newton_relative_tolerance)
    t_setup = time.perf_counter()
    import exudyn as exu
    import exudyn.itemInterface as eii

    hinge, tip = scenario.hinge_nodes(model), scenario.tip_node(model)
    g = (0.0, -float(scenario.gravity))
    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    body, _ = _add_ffrf_body(exu, eii, mbs, model, (0.0, 0.0), (g[0], g[1], 0.0))
    o_ffrf = body['oFFRFreducedOrder']
    o_ground = mbs.AddObject(eii.ObjectGround(referencePosition=[0.0, 0.0, 0.0]))
    m_pivot = mbs.AddMarker(eii.MarkerBodyPosition(bodyNumber=o_ground, localPosition=[0.0, 0.0, 0.0]))
    joint = mbs.AddObject(eii.RevoluteJoint2D(markerNumbers=[m_pivot,
                                                             _node_set_marker(eii, mbs, o_ffrf, hinge)]))
    sensors = _ffrf_state_sensors(exu, eii, mbs, body)
    sensors['tip_deflection'] = _sensor(eii, mbs, eii.SensorSuperElement, bodyNumber=o_ffrf,
                                        meshNodeNumber=int(tip),
                                        outputVariableType=exu.OutputVariableType.DisplacementLocal)
    sensors['tip_position'] = _sensor(eii, mbs, eii.SensorSuperElement, bodyNumber=o_ffrf,
                                      meshNodeNumber=int(tip),
                                      outputVariableType=exu.OutputVariableType.Position)
    sensors['hinge_reaction'] = _sensor(eii, mbs, eii.SensorObject, objectNumber=joint,
                                        outputVariableType=exu.OutputVariableType.Force)
    mbs.Assemble()
    settings = _exudyn_settings(exu, steps, dt, 0.0, spectral_radius, newton_relative_tolerance, verbose)
    setup_time = time.perf_counter() - t_setup
    wall_time = _solve(exu, mbs, settings, verbose)

    t, d = _stored(mbs, sensors, steps, dt)
    kinetic, strain, potential = ffrf_energies(model, (0.0, 0.0), d['rigid'], d['rigid_t'],
                                               d['modal'], d['modal_t'], g)
    zero = np.zeros((1, 6)), np.zeros((1, model.n_modes))
    initial = sum(e[0] for e in ffrf_energies(model, (0.0, 0.0), zero[0], zero[0], zero[1], zero[1], g))
    m_nodal = np.asarray(model.mass @ np.tile([1.0, 0.0], model.n_nodes))[0::2]
    mass = float(m_nodal.sum())
    x_com = float(m_nodal @ model.nodes[:, 0]) / mass
    newton, jacobians = _newton_counts(mbs)
    return {
        't': t,
        'tip_deflection': d['tip_deflection'][:, :2].copy(),
        'tip_position': d['tip_position'][:, :2].copy(),
        'hinge_reaction': d['hinge_reaction'][:, :2].copy(),
        'rotation_angle': d['rigid'][:, 5].copy(),
        'modal_coordinates': d['modal'].copy(),
        'kinetic_energy': kinetic, 'strain_energy': strain, 'potential_energy': potential,
        'total_energy': kinetic + strain + potential,
        'initial_energy': float(initial),
        'released_potential_energy': mass * scenario.gravity * x_com,
        'out_of_plane': np.abs(d['rigid'][:, 2:5]).max(axis=1),
        'wall_time_s': wall_time, 'setup_time_s': setup_time,
        'newton_iterations': newton, 'jacobian_updates': jacobians, 'steps': steps,
    }


def run_slider_crank_flexible_ffrf(model, scenario=SliderCrankFlexible(), dt=1e-4, t_end=None,
                                   spectral_radius=1.0, newton_relative_tolerance=1e-10,
                                   verbose=False):
    """slider-crank-flexible in Exudyn: rigid crank (``ObjectRigidBody2D``, angle prescribed by
    ``scenario.drive``), flexible rod ``model`` (FFRF) joined by ``RevoluteJoint2D`` at its end edge
    node sets to the crank pin and to the slider (``ObjectMassPoint2D`` held on y = 0).

    Returns a dict of arrays on t = dt, ..., t_end: 'mid_span_deflection' (N, 2) body-frame
    displacement of the mid-span node (index 1 is the transverse one), 'slider_x' (N,),
    'crank_angle' (N,), 'rod_angle' (N,), 'pin_reaction', 'slider_reaction' (N, 2),
    'modal_coordinates' (N, m); plus 'wall_time_s', 'setup_time_s', 'newton_iterations',
    'jacobian_updates', 'steps'.
    """
    t_end = scenario.t_end if t_end is None else t_end
    steps = _check(dt, t_end, spectral_radius, newton_relative_tolerance)
    t_setup = time.perf_counter()
    import exudyn as exu
    import exudyn.itemInterface as eii

    r, l = scenario.crank_length, scenario.rod.length
    drive = scenario.drive
    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    body, m_ground = _add_ffrf_body(exu, eii, mbs, model, (r, 0.0), (0.0, 0.0, 0.0))
    o_ffrf = body['oFFRFreducedOrder']

    n_crank = mbs.AddNode(eii.NodeRigidBody2D(referenceCoordinates=[0.0, 0.0, 0.0]))
    o_crank = mbs.AddObject(eii.ObjectRigidBody2D(nodeNumber=n_crank, mass=scenario.crank_mass,
                                                  centerOfMass=[0.5 * r, 0.0],
                                                  inertia=scenario.crank_inertia_pivot))

    def angle(mbs_, t, item, l_offset):
        return drive.angle(t)

    def angle_t(mbs_, t, item, l_offset):
        return drive.angular_velocity(t)

    for coordinate in (0, 1, 2):
        m_c = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=n_crank, coordinate=coordinate))
        kw = dict(offsetUserFunction=angle, offsetUserFunction_t=angle_t) if coordinate == 2 else {}
        mbs.AddObject(eii.CoordinateConstraint(markerNumbers=[m_ground, m_c], **kw))

    n_slider = mbs.AddNode(eii.NodePoint2D(referenceCoordinates=[r + l, 0.0]))
    o_slider = mbs.AddObject(eii.ObjectMassPoint2D(nodeNumber=n_slider, mass=scenario.slider_mass))
    m_sy = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=n_slider, coordinate=1))
    mbs.AddObject(eii.CoordinateConstraint(markerNumbers=[m_ground, m_sy]))

    m_pin = mbs.AddMarker(eii.MarkerBodyPosition(bodyNumber=o_crank, localPosition=[r, 0.0, 0.0]))
    m_slider = mbs.AddMarker(eii.MarkerBodyPosition(bodyNumber=o_slider, localPosition=[0.0, 0.0, 0.0]))
    pin = mbs.AddObject(eii.RevoluteJoint2D(markerNumbers=[
        m_pin, _node_set_marker(eii, mbs, o_ffrf, scenario.crank_pin_nodes(model))]))
    slide = mbs.AddObject(eii.RevoluteJoint2D(markerNumbers=[
        m_slider, _node_set_marker(eii, mbs, o_ffrf, scenario.slider_nodes(model))]))

    sensors = _ffrf_state_sensors(exu, eii, mbs, body)
    sensors['mid_span_deflection'] = _sensor(
        eii, mbs, eii.SensorSuperElement, bodyNumber=o_ffrf,
        meshNodeNumber=int(scenario.mid_span_node(model)),
        outputVariableType=exu.OutputVariableType.DisplacementLocal)
    sensors['slider'] = _sensor(eii, mbs, eii.SensorNode, nodeNumber=n_slider,
                                outputVariableType=exu.OutputVariableType.Position)
    sensors['crank'] = _sensor(eii, mbs, eii.SensorNode, nodeNumber=n_crank,
                               outputVariableType=exu.OutputVariableType.Coordinates)
    for key, joint in (('pin_reaction', pin), ('slider_reaction', slide)):
        sensors[key] = _sensor(eii, mbs, eii.SensorObject, objectNumber=joint,
                               outputVariableType=exu.OutputVariableType.Force)
    mbs.Assemble()
    settings = _exudyn_settings(exu, steps, dt, 0.0, spectral_radius, newton_relative_tolerance, verbose)
    setup_time = time.perf_counter() - t_setup
    wall_time = _solve(exu, mbs, settings, verbose)

    t, d = _stored(mbs, sensors, steps, dt)
    newton, jacobians = _newton_counts(mbs)
    return {
        't': t,
        'mid_span_deflection': d['mid_span_deflection'][:, :2].copy(),
        'slider_x': d['slider'][:, 0].copy(),
        'crank_angle': d['crank'][:, 2].copy(),
        'rod_angle': d['rigid'][:, 5].copy(),
        'pin_reaction': d['pin_reaction'][:, :2].copy(),
        'slider_reaction': d['slider_reaction'][:, :2].copy(),
        'modal_coordinates': d['modal'].copy(),
        'out_of_plane': np.abs(d['rigid'][:, 2:5]).max(axis=1),
        'wall_time_s': wall_time, 'setup_time_s': setup_time,
        'newton_iterations': newton, 'jacobian_updates': jacobians, 'steps': steps,
    }
