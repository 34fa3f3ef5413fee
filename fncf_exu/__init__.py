"""fncf-exu: flexible natural coordinates (FNCF) with a variable modal basis, on Exudyn.

The user-facing names follow Exudyn's vocabulary (``mbs``, objects, constraints, loads, sensors,
``SimulationSettings``, ``SolveDynamic``).
"""
from fncf_exu.errors import (FncfError, LoadError, MaterialError, MeshError, ModeCountError,  # noqa: F401
                             SettingsError, SolverDivergenceError)
from fncf_exu.mesh import PROBE_NODE, RotorGeometry, TriMesh, read_mesh, rotor_mesh  # noqa: F401
from fncf_exu.fe import Material, ModalModel, free_free_modes, rotor_modal_model  # noqa: F401
from fncf_exu.body import FNCFBody  # noqa: F401
from fncf_exu.loads import CyclicForce, NodalLoad, RotorDrive, rotor_cyclic_loads  # noqa: F401
from fncf_exu.system import (LoadBodyNodal, LoadBodyNodalTable, MainSystem, ObjectFNCF, PinnedReference,  # noqa: F401
                             PrescribedRotation, SensorNodeDeflection, SimulationSettings, SolveDynamic,
                             print_progress, time_step_settings)
