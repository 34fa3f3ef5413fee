"""Exudyn's ``objectFFRFreducedOrderTest`` rotor disc (SPEC §14) as an FNCF system: a 3D solid from Abaqus
through Exudyn's FEMinterface, spinning freely at 50 Hz on two spring-damper supports."""
import numpy as np

from fncf_exu.bridges import exudyn_rotor_disc as rd


def rotor_disc_system(model=None, fem=None):
    """mbs of the rotor disc with an FNCF body in the 3D form; sensors ``displacement`` (node 110, global)
    and ``angular_velocity`` (the body frame's)."""
    from fncf_exu import system as fs
    from fncf_exu.fem.modal import ModalModel
    from fncf_exu.items.cartesian_spring_damper import CartesianSpringDamper
    from fncf_exu.items.markers import MarkerBodyPosition, MarkerSuperElementPosition
    from fncf_exu.items.sensors import SensorBody, SensorSuperElement

    if model is None:
        fem = fem if fem is not None else rd.rotor_disc_fem()[0]
        model = ModalModel.FromFEMinterface(fem)
    mbs = fs.MainSystem()
    body = mbs.AddObject(fs.ObjectFNCF(model, form="3d", initialAngularVelocity=rd.SPIN))
    ground = mbs.AddObject(fs.ObjectGround())
    for (nodes, weights), point, k, d in zip(rd.support_node_sets(fem), rd.SUPPORT_POINTS, rd.SUPPORT_STIFFNESS,
                                             rd.SUPPORT_DAMPING):
        m_ground = mbs.AddMarker(MarkerBodyPosition(ground, point))
        m_body = mbs.AddMarker(MarkerSuperElementPosition(body, nodes, weights))
        mbs.AddObject(CartesianSpringDamper((m_ground, m_body), stiffness=k, damping=d))
    mbs.sensor_names = {
        "displacement": mbs.AddSensor(SensorSuperElement(bodyNumber=body, meshNodeNumber=rd.sensor_node(fem),
                                                         outputVariableType="Displacement")),
        "angular_velocity": mbs.AddSensor(SensorBody(body)),
    }
    for name, number in mbs.sensor_names.items():
        mbs.sensors[number].name = name
    return mbs, model


def exudyn_test_data(t, displacement, t_end=rd.END_TIME, sample=rd.SAMPLE_PERIOD):
    """The Exudyn test's sensor array: [t, ux, uy, uz] every ``sample`` s from t = 0 (a zero row) to t_end."""
    grid = np.round(np.arange(0.0, t_end + 0.5 * sample, sample), 12)
    rows = [np.zeros(4)]
    for tg in grid[1:]:
        i = int(np.argmin(np.abs(t - tg)))
        if abs(t[i] - tg) > 1e-9:
            raise ValueError(f"no step at t = {tg!r}: the step must divide the sampling period {sample!r}")
        rows.append(np.concatenate([[tg], displacement[i]]))
    return np.array(rows)
