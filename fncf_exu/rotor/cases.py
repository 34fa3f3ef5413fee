"""The rotor scenarios of SPEC §1 as ready-made systems."""
from fncf_exu import system as fs
from fncf_exu.rotor.drive import RotorDrive
from fncf_exu.rotor.loads import rotor_cyclic_loads
from fncf_exu.rotor.mesher import PROBE_NODE, RotorGeometry

# The runs of the rotor cases (CLI, fncf_exu.app.run, scenarios/) default to ζ = 0.02: polyamide's loss
# factor is a few percent at room temperature, ζ ≈ η/2 (SPEC §12). The systems below default to the
# undamped rotor (ζ = 0), the library's neutral choice.
DEFAULT_DAMPING_RATIO = 0.02


def _damped_body(model, form, damping_ratio, rayleigh):
    return fs.ObjectFNCF(model, form, dampingRatio=damping_ratio,
                         rayleighDamping=(0.0, 0.0) if rayleigh is None else tuple(rayleigh))


def rotor_cyclic_system(model, form="auto", geometry=None, drive=None, loads=None, probe_node=PROBE_NODE,
                        damping_ratio=0.0, rayleigh=None):
    """mbs for rotor-cyclic: the rotor pinned at its reference point, driven, four cyclic paddle loads.

    ``model`` must be a modal model of the rotor mesh of ``geometry`` (the default rotor by default).
    Modal damping ratio ``damping_ratio`` (0: undamped; the rotor runs use ``DEFAULT_DAMPING_RATIO``) and
    optional Rayleigh ``rayleigh`` = (α, β), added to it.
    """
    geometry = geometry or RotorGeometry()
    drive = drive or RotorDrive()
    if loads is None:
        loads = rotor_cyclic_loads(_mesh_of(model), geometry)
    mbs = fs.MainSystem()
    body = mbs.AddObject(_damped_body(model, form, damping_ratio, rayleigh))
    mbs.AddConstraint(fs.PinnedReference(body))
    mbs.AddConstraint(fs.PrescribedRotation(drive, body))
    for load in loads:
        mbs.AddLoad(fs.LoadBodyNodal(load, body))
    mbs.AddSensor(fs.SensorNodeDeflection(probe_node, body))
    mbs.Assemble()
    mbs.drive_function, mbs.load_list, mbs.probe_node = drive, loads, probe_node
    return mbs


def _mesh_of(model):
    from fncf_exu.fem.mesh import TriMesh
    return TriMesh(model.nodes, model.triangles)


def rotor_drum_system(model, history, form="auto", drive=None, probe_node=PROBE_NODE,
                      damping_ratio=0.0, rayleigh=None):
    """mbs for rotor-drum: the driven, pinned rotor under a recorded DEM contact history
    (:class:`fncf_exu.coupling.dem_loads.ContactHistory`, body-frame nodal forces per structural step)."""
    drive = drive or RotorDrive()
    mbs = fs.MainSystem()
    body = mbs.AddObject(_damped_body(model, form, damping_ratio, rayleigh))
    mbs.AddConstraint(fs.PinnedReference(body))
    mbs.AddConstraint(fs.PrescribedRotation(drive, body))
    if history.nodes.size:
        mbs.AddLoad(fs.LoadBodyNodalTable(history.nodes, history.t, history.nodal_forces, body))
    mbs.AddSensor(fs.SensorNodeDeflection(probe_node, body))
    mbs.Assemble()
    mbs.drive_function, mbs.probe_node = drive, probe_node
    return mbs
