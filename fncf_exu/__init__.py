"""fncf-exu: flexible natural coordinates (FNCF) with a variable modal basis, on Exudyn.

The user-facing names follow Exudyn's vocabulary (``mbs``, objects, constraints, loads, sensors,
``SimulationSettings``, ``SolveDynamic``).
"""
import os

# The matrices here are small (tens to hundreds of rows): a threaded BLAS only adds synchronisation, and on a
# loaded 2-core machine it made one 170×170 inverse take 0.25 s instead of 1 ms. Set before numpy loads.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from fncf_exu.errors import (FncfError, LoadError, MaterialError, MeshError, ModeCountError,  # noqa: F401
                             SettingsError, SolverDivergenceError)
from fncf_exu.rotor.mesher import PROBE_NODE, RotorGeometry, rotor_mesh  # noqa: F401
from fncf_exu.fem.mesh import TriMesh, read_mesh  # noqa: F401
from fncf_exu.fem.modal import Material, ModalModel, free_free_modes  # noqa: F401
from fncf_exu.rotor.model import rotor_modal_model  # noqa: F401
from fncf_exu.items.body_fncf import FNCFBody  # noqa: F401
from fncf_exu.rotor.loads import CyclicForce, NodalLoad, rotor_cyclic_loads  # noqa: F401
from fncf_exu.rotor.drive import RotorDrive  # noqa: F401
from fncf_exu.system import (DynamicSolver, LoadBodyExternal, LoadBodyNodal, LoadBodyNodalTable,  # noqa: F401
                             MainSystem, ObjectFNCF, ObjectGround,
                             ObjectMassPoint, ObjectMassPoint2D, ObjectRigidBody, ObjectRigidBody2D, PinnedReference,
                             PrescribedRotation, SensorNodeDeflection, SimulationSettings, SolveDynamic, SolveStatic,
                             print_progress, time_step_settings)
