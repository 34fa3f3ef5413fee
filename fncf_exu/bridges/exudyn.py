"""Reference solution with Exudyn's own fixed-basis FFRF body (SPEC §7).

The 2D model is embedded at z = 0 and handed to ``ObjectFFRFreducedOrder`` through a
hand-filled ``FEMinterface``; Exudyn's eigen solver is not used (it fails on a z = 0 mesh).

Exudyn facts this module relies on (checked in exudyn 1.13.6, FEM.py / C++ sources):
- ``ObjectFFRFreducedOrderInterface`` reduces ``massMatrix`` and ``stiffnessMatrix`` with
  ``modeBasis['matrix']`` itself; ``eigenValues`` (ω², rad²/s²) is only used by
  ``GetEigenFrequenciesHz``. ``surface`` is only used for drawing and may be empty.
- The rigid-body node sits at ``positionRef`` and the mesh positions are taken relative to it
  (the centre of mass is passed separately), so the frame origin is the mesh origin = pin.
- ``MarkerSuperElementPosition`` uses the weights as given: position Σ wᵢ xᵢ, so a force F
  on it gives wᵢ·F on node i (no renormalisation, only a warning if Σw ≠ 1).
"""
import math
import time

import numpy as np
import scipy.sparse as sp

from fncf_exu.errors import LoadError, SettingsError, SolverDivergenceError

# Measured on the 848-node rotor, h = 1e-4, rotor-cyclic, 5 interleaved repeats: EXUdense,
# EigenSparse and EigenDense all ~600-750 µs/step at m = 50 and ~75-100 at m = 8, within noise.
# Modified Newton factorises once per run, so the solve is not the bottleneck (the FFRF
# residual and Python load callbacks are); keep Exudyn's default dense LU.
_LINEAR_SOLVER = "EXUdense"


def _embed_3d(model):
    """Return (positions (n,3), M3, K3, Phi3) for the z = 0 embedding."""
    n = model.n_nodes
    M2 = sp.coo_matrix(model.mass)
    K2 = sp.coo_matrix(model.stiffness)
    # 2D dof i = 2p + c  ->  3D dof 3p + c
    m2to3 = 3 * (np.arange(2 * n) // 2) + np.arange(2 * n) % 2

    Mxx = sp.csr_matrix(model.mass)[0::2, 0::2].tocoo()   # scalar mass = xx block
    rows = np.concatenate([m2to3[M2.row], 3 * Mxx.row + 2])
    cols = np.concatenate([m2to3[M2.col], 3 * Mxx.col + 2])
    vals = np.concatenate([M2.data, Mxx.data])
    M3 = sp.csr_matrix((vals, (rows, cols)), shape=(3 * n, 3 * n))
    K3 = sp.csr_matrix((K2.data, (m2to3[K2.row], m2to3[K2.col])), shape=(3 * n, 3 * n))

    Phi3 = np.zeros((3 * n, model.n_modes))
    Phi3[m2to3] = model.Phi
    pos = np.zeros((n, 3))
    pos[:, :2] = model.nodes
    return pos, M3, K3, Phi3


def ffrf_interface(model):
    """``ObjectFFRFreducedOrderInterface`` of ``model`` embedded at z = 0 (SPEC §7).

    Rxyz rigid-body node: with the x/y rotations held at 0, coordinate 5 is exactly the angle
    about z (Euler parameters, the default, cannot be prescribed by a linear coordinate constraint).
    """
    from exudyn.FEM import FEMinterface, ObjectFFRFreducedOrderInterface
    pos, M3, K3, Phi3 = _embed_3d(model)
    fem = FEMinterface()
    fem.nodes = {'Position': pos}
    fem.massMatrix = M3
    fem.stiffnessMatrix = K3
    fem.modeBasis = {'matrix': Phi3, 'type': 'NormalModes'}
    fem.eigenValues = model.omega ** 2
    fem.surface = [{'Name': 'body', 'Trigs': np.asarray(model.triangles, dtype=int)}]  # drawing only
    return ObjectFFRFreducedOrderInterface(fem, rigidBodyNodeType='NodeType.RotationRxyz')


def check_run(dt, t_end, spectral_radius, newton_relative_tolerance):
    """The step count of an Exudyn run, after checking its settings (typed errors naming the value)."""
    if not (np.isfinite(dt) and dt > 0):
        raise SettingsError(f"dt must be finite and > 0, got {dt!r}")
    if not (np.isfinite(t_end) and t_end > 0):
        raise SettingsError(f"t_end must be finite and > 0, got {t_end!r}")
    steps = int(round(t_end / dt))
    if steps < 1:
        raise SettingsError(f"t_end={t_end!r} is shorter than half a step dt={dt!r}")
    if not 0.0 <= spectral_radius <= 1.0:
        raise SettingsError(f"spectral_radius must lie in [0, 1], got {spectral_radius!r}")
    if not (np.isfinite(newton_relative_tolerance) and newton_relative_tolerance > 0):
        raise SettingsError(f"newton_relative_tolerance must be > 0, got {newton_relative_tolerance!r}")
    return steps


def _check_inputs(model, loads, probe_node, dt, t_end, spectral_radius, newton_relative_tolerance):
    steps = check_run(dt, t_end, spectral_radius, newton_relative_tolerance)
    if not 0 <= int(probe_node) < model.n_nodes:
        raise LoadError(f"probe_node {probe_node!r} outside [0, {model.n_nodes})")
    for load in loads:
        if load.nodes.min() < 0 or load.nodes.max() >= model.n_nodes:
            raise LoadError(f"load nodes {load.nodes.tolist()} outside [0, {model.n_nodes})")
    return steps


def _exudyn_settings(exu, steps, dt, t_start, spectral_radius, newton_relative_tolerance, verbose):
    """Exudyn generalized-α settings on a fixed grid of ``steps`` steps of ``dt``."""
    settings = exu.SimulationSettings()
    ti = settings.timeIntegration
    ti.numberOfSteps = steps
    ti.startTime = t_start
    ti.endTime = t_start + steps * dt
    ti.verboseMode = 1 if verbose else 0
    ti.generalizedAlpha.spectralRadius = spectral_radius
    ti.generalizedAlpha.computeInitialAccelerations = True
    ti.newton.relativeTolerance = newton_relative_tolerance
    ti.newton.useModifiedNewton = True
    ti.adaptiveStep = False                    # fixed grid; a Newton failure raises instead
    settings.solution.file.write = False       # = solutionSettings.writeSolutionToFile (deprecated name)
    settings.solution.sensors.writePeriod = 0.5 * dt   # every step
    settings.show.computationTime = bool(verbose)
    settings.show.statistics = bool(verbose)
    settings.linearSolver.solverType = getattr(exu.LinearSolverType, _LINEAR_SOLVER)
    return settings


def _solve(exu, mbs, settings, verbose):
    start = time.perf_counter()
    try:
        mbs.SolveDynamic(settings, solverType=exu.DynamicSolverType.GeneralizedAlpha,
                         showHints=bool(verbose), showCausingItems=bool(verbose))
    except Exception as exc:   # exudyn raises its own SolverError / RuntimeError
        raise SolverDivergenceError(f"Exudyn generalized-alpha failed: {exc}") from exc
    return time.perf_counter() - start


def _newton_counts(mbs):
    solver = mbs.sys.get('dynamicSolver') if hasattr(mbs, 'sys') else None
    if solver is None:
        return None, None
    return int(solver.it.newtonStepsCount), int(solver.it.newtonJacobiCount)


def run_exudyn_ffrf(model, drive, loads, probe_node, dt, t_end, spectral_radius=0.9,
                    newton_relative_tolerance=1e-10, verbose=False,
                    initial_modal_coordinates=None, initial_modal_velocities=None, damping=None):
    """Simulate ``model`` pinned at the body origin, rotation prescribed by ``drive``, under
    body-frame ``loads``, with Exudyn's ``ObjectFFRFreducedOrder`` and generalized-α.

    Returns a dict: 't' (N,) = dt, 2dt, ..., t_end; 'probe_deflection' (N, 2) body-frame
    displacement of ``probe_node``; 'wall_time_s' (SolveDynamic only); 'setup_time_s';
    'newton_iterations'; 'jacobian_updates'; 'steps'; plus 'probe_position' (N, 2) global position and
    'rotation_angle' (N,) of the reference node, for checks; 'modal_coordinates' (N, m), on ``model.Phi``.
    ``initial_modal_coordinates``/``velocities`` (m,) start the body deformed/moving. ``damping`` (m,):
    modal damping d_k, set as ``dampingMatrixReduced`` = diag(d) (the same D as the FNCF body; for
    Rayleigh damping it equals the interface's α·M_red + β·K_red up to K_red's round-off).
    """
    loads = list(loads)
    steps = _check_inputs(model, loads, probe_node, dt, t_end, spectral_radius,
                          newton_relative_tolerance)
    t_setup = time.perf_counter()

    import exudyn as exu                      # lazy: other solvers must not need exudyn
    import exudyn.itemInterface as eii

    m = model.n_modes
    cms = ffrf_interface(model)

    theta0 = float(drive.angle(0.0))
    c0, s0 = np.cos(theta0), np.sin(theta0)
    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    body = cms.AddObjectFFRFreducedOrder(
        mbs, positionRef=[0.0, 0.0, 0.0], initialVelocity=[0.0, 0.0, 0.0],
        rotationMatrixRef=np.array([[c0, -s0, 0.0], [s0, c0, 0.0], [0.0, 0.0, 1.0]]),
        initialAngularVelocity=[0.0, 0.0, float(drive.angular_velocity(0.0))])
    n_rigid, n_modal, o_ffrf = body['nRigidBody'], body['nGenericODE2'], body['oFFRFreducedOrder']
    if damping is not None:
        damping = np.asarray(damping, dtype=float)
        if damping.shape != (m,) or not np.all(np.isfinite(damping)) or np.any(damping < 0):
            raise SettingsError(f"damping must be {m} finite values >= 0, got shape {damping.shape}")
        if np.any(damping):
            matrix = exu.MatrixContainer()
            matrix.SetWithDenseMatrix(np.diag(damping), useDenseMatrix=False)
            mbs.SetObjectParameter(o_ffrf, 'dampingMatrixReduced', matrix)

    if initial_modal_coordinates is not None or initial_modal_velocities is not None:
        for key, value in (('initialCoordinates', initial_modal_coordinates),
                           ('initialCoordinates_t', initial_modal_velocities)):
            if value is not None:
                value = np.asarray(value, dtype=float)
                if value.shape != (m,) or not np.all(np.isfinite(value)):
                    raise SettingsError(f"{key} must be a finite ({m},) vector, got shape {value.shape}")
                mbs.SetNodeParameter(n_modal, key, value.tolist())

    ground = mbs.AddNode(eii.NodePointGround(referenceCoordinates=[0.0, 0.0, 0.0]))
    m_ground = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=ground, coordinate=0))

    def angle_offset(mbs_, t, item, l_offset):
        return drive.angle(t) - theta0        # coordinates exclude the reference angle

    def angle_offset_t(mbs_, t, item, l_offset):
        return drive.angular_velocity(t)

    for coordinate in range(6):               # x, y, z, rot_x, rot_y, rot_z
        m_node = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=n_rigid, coordinate=coordinate))
        if coordinate == 5:
            mbs.AddObject(eii.CoordinateConstraint(markerNumbers=[m_ground, m_node],
                                                   offsetUserFunction=angle_offset,
                                                   offsetUserFunction_t=angle_offset_t))
        else:
            mbs.AddObject(eii.CoordinateConstraint(markerNumbers=[m_ground, m_node]))

    for load in loads:
        marker = mbs.AddMarker(eii.MarkerSuperElementPosition(
            bodyNumber=o_ffrf, meshNodeNumbers=load.nodes.tolist(),
            weightingFactors=load.weights.tolist()))

        def global_force(mbs_, t, load_vector, load=load, dx=float(load.direction[0]),
                         dy=float(load.direction[1])):
            # rotation is prescribed exactly, so A(θ(t)) is the body's rotation
            theta = drive.angle(t)
            c, s = math.cos(theta), math.sin(theta)
            f = load.value(t)
            return [f * (c * dx - s * dy), f * (s * dx + c * dy), 0.0]

        mbs.AddLoad(eii.LoadForceVector(markerNumber=marker, loadVector=[0.0, 0.0, 0.0],
                                        loadVectorUserFunction=global_force))

    sensors = {}
    for key, output in (('disp', exu.OutputVariableType.DisplacementLocal),
                        ('pos', exu.OutputVariableType.Position)):
        sensors[key] = mbs.AddSensor(eii.SensorSuperElement(
            bodyNumber=o_ffrf, meshNodeNumber=int(probe_node), outputVariableType=output,
            storeInternal=True, writeToFile=False))
    sensors['angle'] = mbs.AddSensor(eii.SensorNode(
        nodeNumber=n_rigid, outputVariableType=exu.OutputVariableType.Coordinates,
        storeInternal=True, writeToFile=False))
    for key, output in (('modal', exu.OutputVariableType.Coordinates),
                        ('modal_t', exu.OutputVariableType.Coordinates_t)):
        sensors[key] = mbs.AddSensor(eii.SensorNode(nodeNumber=n_modal, outputVariableType=output,
                                                    storeInternal=True, writeToFile=False))
    mbs.Assemble()

    settings = _exudyn_settings(exu, steps, dt, 0.0, spectral_radius, newton_relative_tolerance, verbose)
    setup_time = time.perf_counter() - t_setup

    wall_time = _solve(exu, mbs, settings, verbose)

    def samples(key):
        data = np.asarray(mbs.GetSensorStoredData(sensors[key]))
        return data[:, 0], data[:, 1:]

    t_disp, disp = samples('disp')
    _, position = samples('pos')
    _, coords = samples('angle')
    _, modal = samples('modal')
    _, modal_t = samples('modal_t')
    # sensors also hold t = 0; keep exactly t = dt, ..., t_end
    t_grid = dt * np.arange(1, steps + 1)
    keep = np.searchsorted(t_disp, t_grid - 0.25 * dt)
    if keep.max() >= t_disp.size or not np.allclose(t_disp[keep], t_grid, rtol=0, atol=1e-6 * dt):
        raise SolverDivergenceError(f"Exudyn sensor times do not match the step grid "
                                    f"({t_disp.size} samples for {steps} steps)")

    newton, jacobians = _newton_counts(mbs)
    if verbose:
        print(f"exudyn FFRF: {m} modes, {steps} steps, {wall_time:.3f} s, "
              f"{newton} Newton iterations")
    return {
        't': t_grid,
        'probe_deflection': disp[keep, :2].copy(),
        'probe_position': position[keep, :2].copy(),
        'rotation_angle': coords[keep, 5] + theta0,
        'modal_coordinates': modal[keep].copy(),
        'mode_energy': 0.5 * modal_t[keep] ** 2 + 0.5 * (model.omega * modal[keep]) ** 2,
        'wall_time_s': wall_time,
        'setup_time_s': setup_time,
        'newton_iterations': newton,
        'jacobian_updates': jacobians,
        'steps': steps,
    }


def run_exudyn_ffrf_free_spin(model, omega0, dt, t_end, spectral_radius=0.9, newton_relative_tolerance=1e-10,
                              initial_modal_coordinates=None):
    """Exudyn's FFRF body (rigid node with Euler parameters) pinned at its origin, free to turn, starting
    at ω_z = ``omega0`` (and modal coordinates ``initial_modal_coordinates``) with no load.
    Returns {'t', 'omega_z' (N,), 'wall_time_s'} on t = dt … t_end."""
    steps = _check_inputs(model, [], 0, dt, t_end, spectral_radius, newton_relative_tolerance)
    if not np.isfinite(omega0):
        raise SettingsError(f"omega0 must be finite, got {omega0!r}")
    import exudyn as exu
    import exudyn.itemInterface as eii
    from exudyn.FEM import FEMinterface, ObjectFFRFreducedOrderInterface
    pos, M3, K3, Phi3 = _embed_3d(model)
    fem = FEMinterface()
    fem.nodes = {'Position': pos}
    fem.massMatrix, fem.stiffnessMatrix = M3, K3
    fem.modeBasis = {'matrix': Phi3, 'type': 'NormalModes'}
    fem.eigenValues = model.omega ** 2
    fem.surface = [{'Name': 'body', 'Trigs': np.asarray(model.triangles, dtype=int)}]
    cms = ObjectFFRFreducedOrderInterface(fem)            # default rigid node: Euler parameters
    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    body = cms.AddObjectFFRFreducedOrder(mbs, positionRef=[0.0, 0.0, 0.0], initialVelocity=[0.0, 0.0, 0.0],
                                         initialAngularVelocity=[0.0, 0.0, float(omega0)])
    n_rigid = body['nRigidBody']
    if initial_modal_coordinates is not None:
        mbs.SetNodeParameter(body['nGenericODE2'], 'initialCoordinates',
                             np.asarray(initial_modal_coordinates, dtype=float).tolist())
    ground = mbs.AddNode(eii.NodePointGround(referenceCoordinates=[0.0, 0.0, 0.0]))
    m_ground = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=ground, coordinate=0))
    for coordinate in range(3):                           # the pin; rotation free
        m_node = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=n_rigid, coordinate=coordinate))
        mbs.AddObject(eii.CoordinateConstraint(markerNumbers=[m_ground, m_node]))
    sensor = mbs.AddSensor(eii.SensorNode(nodeNumber=n_rigid, outputVariableType=exu.OutputVariableType.AngularVelocity,
                                          storeInternal=True, writeToFile=False))
    mbs.Assemble()
    settings = _exudyn_settings(exu, steps, dt, 0.0, spectral_radius, newton_relative_tolerance, False)
    wall = _solve(exu, mbs, settings, False)
    data = np.asarray(mbs.GetSensorStoredData(sensor))
    t_grid = dt * np.arange(1, steps + 1)
    keep = np.searchsorted(data[:, 0], t_grid - 0.25 * dt)
    return {'t': t_grid, 'omega_z': data[keep, 3].copy(), 'wall_time_s': wall}


def run_exudyn_fncf(mbs_fncf, simulation_settings, newton_relative_tolerance=1e-10, verbose=False):
    """The FNCF body of an assembled :class:`fncf_exu.system.MainSystem`, same form, modes, drive and
    loads, registered into a real Exudyn mbs and solved by Exudyn's generalized-α.

    NodeGenericODE2 + ObjectGenericODE2 carry the constant M and K and the body-frame loads
    (``forceUserFunction``, Q = P(t) ρ); one ObjectConnectorCoordinateVector carries every
    constraint (orthonormality, bilinear, pin, drive) through ``constraintUserFunction`` and its
    dense ``jacobianUserFunction``; the body's modal damping is ObjectGenericODE2's ``dampingMatrix``.
    Returns a dict like :func:`run_exudyn_ffrf`.
    """
    import exudyn as exu
    import exudyn.itemInterface as eii

    t_setup = time.perf_counter()
    ti = simulation_settings.timeIntegration
    ti.validate()
    problem = mbs_fncf.problem(None)
    body, lay = problem.body, problem.lay
    nq, nc = problem.nq, problem.nc
    q0, v0 = problem.initial_coordinates(ti.startTime)
    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    # reference coordinates 0: the node's coordinates are the FNCF coordinates themselves
    node = mbs.AddNode(eii.NodeGenericODE2(referenceCoordinates=[0.0] * nq, initialCoordinates=q0.tolist(),
                                           initialCoordinates_t=v0.tolist(), numberOfODE2Coordinates=nq))

    def loads(mbs_, t, item, q, q_t):
        return problem.arrays.loads(problem.F(t), np.asarray(q))

    damping = {"dampingMatrix": problem.damping} if np.any(problem.damping) else {}
    mbs.AddObject(eii.ObjectGenericODE2(nodeNumbers=[node], massMatrix=problem.mass,
                                        stiffnessMatrix=problem.stiffness, **damping,
                                        forceUserFunction=loads if mbs_fncf.loads else 0))
    ground = mbs.AddNode(eii.NodePointGround())
    markers = [mbs.AddMarker(eii.MarkerNodeCoordinates(nodeNumber=node)),
               mbs.AddMarker(eii.MarkerNodeCoordinates(nodeNumber=ground))]

    def constraint(mbs_, t, item, q, q_t, velocity_level):
        return problem.constraints(t, np.asarray(q)[:nq])

    def jacobian(mbs_, t, item, q, q_t, velocity_level):
        return problem.jacobians(t, np.asarray(q)[:nq], np.zeros(nc))[1]

    mbs.AddObject(eii.ObjectConnectorCoordinateVector(markerNumbers=markers, scalingMarker0=np.zeros((nc, 1)),
                                                      constraintUserFunction=constraint,
                                                      jacobianUserFunction=jacobian))
    coords = mbs.AddSensor(eii.SensorNode(nodeNumber=node, outputVariableType=exu.OutputVariableType.Coordinates,
                                          storeInternal=True, writeToFile=False))
    coords_t = mbs.AddSensor(eii.SensorNode(nodeNumber=node, outputVariableType=exu.OutputVariableType.Coordinates_t,
                                            storeInternal=True, writeToFile=False))
    mbs.Assemble()
    steps, dt = ti.numberOfSteps, ti.stepSize
    settings = _exudyn_settings(exu, steps, dt, ti.startTime, ti.generalizedAlpha.spectralRadius,
                                newton_relative_tolerance, verbose)
    setup_time = time.perf_counter() - t_setup
    wall_time = _solve(exu, mbs, settings, verbose)

    data = np.asarray(mbs.GetSensorStoredData(coords))
    data_t = np.asarray(mbs.GetSensorStoredData(coords_t))
    t_grid = ti.startTime + dt * np.arange(1, steps + 1)
    keep = np.searchsorted(data[:, 0], t_grid - 0.25 * dt)
    if keep.max() >= data.shape[0] or not np.allclose(data[keep, 0], t_grid, rtol=0, atol=1e-6 * dt):
        raise SolverDivergenceError(f"Exudyn sensor times do not match the step grid "
                                    f"({data.shape[0]} samples for {steps} steps)")
    q, v = data[keep, 1:], data_t[keep, 1:]
    probe = mbs_fncf.sensors[0].node
    newton, jacobians = _newton_counts(mbs)
    return {
        't': t_grid,
        'probe_deflection': np.array([body.deflection(lay, qi, probe) for qi in q]),
        'mode_energy': np.array([body.modal_energy(lay, qi, vi) for qi, vi in zip(q, v)]),
        'q': q, 'v': v,
        'constraint_residual': np.array([np.max(np.abs(problem.constraints(t, qi))) for t, qi in zip(t_grid, q)]),
        'wall_time_s': wall_time,
        'setup_time_s': setup_time,
        'newton_iterations': newton,
        'jacobian_updates': jacobians,
        'steps': steps,
    }
