"""Exudyn's own FFRF peer test, ``TestModels/objectFFRFreducedOrderTest.py`` (SPEC §14).

A rotor (shaft with a disc, 48 C3D8, 115 nodes) from Abaqus, stiffness × 1e-2, 0.1 kg unbalance at
node 9, 8 free-free modes, spinning freely at 50 Hz about z on two Cartesian spring-dampers; built
here with Exudyn's ``ObjectFFRFreducedOrder`` as the Exudyn test builds it.

Exudyn facts used (exudyn 1.13.6, FEM.py):
- ``ComputeEigenmodes(8, excludeRigidBodyModes=6, useSparseSolver=True)`` is ``eigsh(K, 14, M,
  sigma=0)``: the modes are mass-normalised by ARPACK, not re-orthogonalised against the rigid
  modes; ``eigenValues`` are |ω²|.
- ``GetNodesInPlane(p, n)`` keeps nodes with |(x − p)·n| ≤ 1e-5, in node order.
- The Exudyn test's value is ``0.01 * abs(GetSensorStoredData(sDisp)).sum()`` (time column included;
  the sensor writes every 1e-4 s from t = 0, 101 rows).
"""
import time
from importlib import resources
from pathlib import Path

import numpy as np

from fncf_exu.errors import SettingsError, SolverDivergenceError

# The model of the Exudyn test, SPEC §14.
N_MODES = 8
STIFFNESS_SCALE = 1e-2
UNBALANCE_POINT = (0.0, 0.19598444, 0.15)     # node 9 (0-based), r = 0.196 m on the disc
UNBALANCE_MASS = 0.1
SPIN = 50.0 * 2.0 * np.pi                      # rad/s about z
SUPPORT_POINTS = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.5))
SUPPORT_STIFFNESS = ((2e8, 2e8, 2e8), (2e8, 2e8, 0.0))
SUPPORT_DAMPING = ((2e6, 2e6, 2e6), (2e6, 2e6, 2e6))
SENSOR_POINT = (0.0, 0.0, 0.25)
STEP = 1e-4
END_TIME = 0.01
SAMPLE_PERIOD = 1e-4
SPECTRAL_RADIUS = 0.5

# Exudyn's reference for this test's ``testResult`` (0.01 × Σ|data|): runTestSuiteRefSol.py in
# github.com/jgerstmayr/EXUDYN, main/pythonDev/TestModels/, value set 2022-03-18 (commit 1d942e01),
# unchanged at commit e44aca1b (2026-08-05, Exudyn 1.11.0 final). The test file itself still
# quotes the older 0.5354530110580623 (2020-05-26, before the 2022 sensor-accuracy change) for Σ|data|.
EXUDYN_REFERENCE_TEST_RESULT = 0.0053552332680605694


def data_dir():
    """Folder of the packaged Abaqus files (``rotorDiscTest.inp`` and its matrices)."""
    return Path(str(resources.files("fncf_exu.data") / "exudyn_rotor_disc"))


def rotor_disc_fem(directory=None, n_modes=N_MODES, compute_modes=True):
    """Exudyn ``FEMinterface`` of the test: Abaqus import, matrices, K × 1e-2, 0.1 kg at node 9,
    ``n_modes`` free-free modes (``ComputeEigenmodes``, sparse). Returns (fem, unbalance_node)."""
    from fncf_exu.fem.abaqus import read_abaqus_fem
    directory = Path(directory) if directory is not None else data_dir()
    fem = read_abaqus_fem(directory / "rotorDiscTest.inp", directory / "rotorDiscTestMASS1.mtx",
                          directory / "rotorDiscTestSTIF1.mtx", type_name="Instance", name="rotor-1")
    fem.ScaleStiffnessMatrix(STIFFNESS_SCALE)
    node = fem.GetNodeAtPoint(point=list(UNBALANCE_POINT))
    fem.AddNodeMass(node, UNBALANCE_MASS)
    if compute_modes:
        fem.ComputeEigenmodes(n_modes, excludeRigidBodyModes=6, useSparseSolver=True)
    return fem, node


def support_node_sets(fem):
    """[(nodes, weights)] of the two supports (planes z = 0 and z = 0.5, uniform weights), in
    the order of :data:`SUPPORT_POINTS`."""
    out = []
    for p in SUPPORT_POINTS:
        nodes = np.asarray(fem.GetNodesInPlane(list(p), [0, 0, 1]), dtype=int)
        out.append((nodes, np.full(nodes.size, 1.0 / nodes.size)))
    return out


def sensor_node(fem):
    """Mesh node at (0, 0, 0.25), the displacement sensor of the test."""
    return int(fem.GetNodeAtPoint(list(SENSOR_POINT)))


def test_result_of(sensor_data):
    """The Exudyn test's value: 0.01 × Σ|stored sensor data| (time column included)."""
    return 0.01 * float(np.abs(np.asarray(sensor_data)).sum())


def check_settings(dt=STEP, t_end=END_TIME, spectral_radius=SPECTRAL_RADIUS):
    """The step count of a run of the test, or SettingsError naming the value that does not fit."""
    for name, value in (("dt", dt), ("t_end", t_end)):
        if not (isinstance(value, (int, float, np.floating)) and np.isfinite(value) and value > 0):
            raise SettingsError(f"{name} must be finite and > 0, got {value!r}")
    if not (isinstance(spectral_radius, (int, float, np.floating)) and 0.0 <= spectral_radius <= 1.0):
        raise SettingsError(f"spectral_radius must lie in [0, 1], got {spectral_radius!r}")
    steps = int(round(t_end / dt))
    if steps < 1 or abs(steps * dt - t_end) > 1e-9 * t_end:
        raise SettingsError(f"t_end={t_end!r} is not a whole number of steps dt={dt!r}")
    ratio = SAMPLE_PERIOD / dt
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise SettingsError(f"dt={dt!r} must divide the sensor period {SAMPLE_PERIOD} s")
    return steps


def run_exudyn_rotor_disc(dt=STEP, t_end=END_TIME, spectral_radius=SPECTRAL_RADIUS, fem=None,
                          newton_relative_tolerance=None, verbose=False, motion=False):
    """Run the Exudyn test model with ``ObjectFFRFreducedOrder`` and generalized-α.

    Only ``dt``, ``t_end``, ``spectral_radius`` (and, if given, Newton's relative tolerance; default
    Exudyn's) differ from the Exudyn test; the sensor is always sampled every 1e-4 s from t = 0,
    so ``test_result`` compares across ``dt``. Returns a dict: 'sensor' (N, 4) [t, ux, uy, uz] of
    node 110 (global displacement), 'test_result', 'omega_z_end' (rad/s, reference node),
    'angular_velocity' (N, 4), 'frequencies_hz' (8,), 'wall_time_s' (SolveDynamic only),
    'newton_iterations', 'steps'. ``motion``: also 'frame_position' (N, 3), 'frame_rotation' (N, 3, 3)
    of the reference node and 'modal_coordinates' (N, m) in the FEMinterface's mode basis, on the same rows.
    """
    steps = check_settings(dt, t_end, spectral_radius)

    import exudyn as exu
    import exudyn.itemInterface as eii
    from exudyn.FEM import ObjectFFRFreducedOrderInterface

    if fem is None:
        fem, _ = rotor_disc_fem()
    cms = ObjectFFRFreducedOrderInterface(fem)
    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    body = cms.AddObjectFFRFreducedOrder(mbs, positionRef=[0, 0, 0], initialVelocity=[0, 0, 0],
                                         initialAngularVelocity=[0, 0, SPIN])
    o_ffrf, n_rigid = body["oFFRFreducedOrder"], body["nRigidBody"]
    ground = mbs.AddObject(eii.ObjectGround(referencePosition=[0, 0, 0]))
    for (nodes, weights), p, k, d in zip(support_node_sets(fem), SUPPORT_POINTS, SUPPORT_STIFFNESS,
                                         SUPPORT_DAMPING):
        m_ground = mbs.AddMarker(eii.MarkerBodyPosition(bodyNumber=ground, localPosition=list(p)))
        m_body = mbs.AddMarker(eii.MarkerSuperElementPosition(
            bodyNumber=o_ffrf, meshNodeNumbers=nodes, weightingFactors=weights))
        mbs.AddObject(eii.CartesianSpringDamper(markerNumbers=[m_body, m_ground], stiffness=list(k),
                                                damping=list(d)))
    s_disp = mbs.AddSensor(eii.SensorSuperElement(
        bodyNumber=o_ffrf, meshNodeNumber=sensor_node(fem), storeInternal=True,
        outputVariableType=exu.OutputVariableType.Displacement))
    s_omega = mbs.AddSensor(eii.SensorNode(nodeNumber=n_rigid, storeInternal=True,
                                           outputVariableType=exu.OutputVariableType.AngularVelocity))
    if motion:
        n_modal = body["nGenericODE2"]
        s_motion = [mbs.AddSensor(eii.SensorNode(nodeNumber=n, storeInternal=True, outputVariableType=v))
                    for n, v in ((n_rigid, exu.OutputVariableType.Position),
                                 (n_rigid, exu.OutputVariableType.RotationMatrix),
                                 (n_modal, exu.OutputVariableType.Coordinates))]
    mbs.Assemble()

    settings = exu.SimulationSettings()
    ti = settings.timeIntegration
    ti.numberOfSteps = steps
    ti.endTime = t_end
    ti.verboseMode = 1 if verbose else 0
    ti.newton.useModifiedNewton = True
    if newton_relative_tolerance is not None:
        ti.newton.relativeTolerance = newton_relative_tolerance
    ti.generalizedAlpha.spectralRadius = spectral_radius
    settings.solution.file.writePeriod = SAMPLE_PERIOD      # = solutionSettings.solutionWritePeriod
    settings.solution.sensors.writePeriod = SAMPLE_PERIOD   # = solutionSettings.sensorsWritePeriod
    settings.solution.file.write = False                    # = solutionSettings.writeSolutionToFile
    start = time.perf_counter()
    try:
        mbs.SolveDynamic(settings)
    except Exception as exc:     # exudyn raises its own error types
        raise SolverDivergenceError(f"Exudyn generalized-alpha failed on the rotor disc: {exc}") from exc
    wall = time.perf_counter() - start

    data = np.asarray(mbs.GetSensorStoredData(s_disp))
    omega = np.asarray(mbs.GetSensorStoredData(s_omega))
    expected_rows = int(round(t_end / SAMPLE_PERIOD)) + 1
    if data.shape[0] != expected_rows or abs(data[-1, 0] - t_end) > 1e-9:
        raise SolverDivergenceError(f"sensor holds {data.shape[0]} rows ending at t={data[-1, 0]!r}, "
                                    f"expected {expected_rows} ending at {t_end}")
    solver = mbs.sys.get("dynamicSolver") if hasattr(mbs, "sys") else None
    extra = {}
    if motion:
        pos, rot, modal = (np.asarray(mbs.GetSensorStoredData(s))[:, 1:] for s in s_motion)
        extra = {"frame_position": pos, "frame_rotation": rot.reshape(-1, 3, 3), "modal_coordinates": modal}
    return {**extra,
        "sensor": data,
        "test_result": test_result_of(data),
        "omega_z_end": float(omega[-1, 3]),
        "angular_velocity": omega,
        "frequencies_hz": np.asarray(fem.GetEigenFrequenciesHz(), dtype=float),
        "wall_time_s": wall,
        "newton_iterations": None if solver is None else int(solver.it.newtonStepsCount),
        "steps": steps,
    }
