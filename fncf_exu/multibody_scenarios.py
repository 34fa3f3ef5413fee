"""Geometry, material, meshes, drive and node sets of the multibody scenarios (SPEC §11).

One definition for every solver: the FNCF scenario and its Exudyn FFRF twin
(:mod:`fncf_exu.bridges.exudyn_multibody`) take their meshes and node sets from here, so they
join, load and probe exactly the same nodes.
"""
from dataclasses import dataclass

import numpy as np

from fncf_exu.errors import SettingsError
from fncf_exu.fem.modal import Material, free_free_modes
from fncf_exu.fem.shapes import edge_nodes, nearest_node, rectangle_mesh
from fncf_exu.items.ramp_drive import RampDrive

POLYAMIDE = Material(E=2.5e9, nu=0.39, rho=1140.0, thickness=0.020)
STEEL_ROD = Material(E=2.06e11, nu=0.3, rho=7800.0, thickness=0.008)


@dataclass(frozen=True)
class FlexibleBeam:
    """A rectangular beam [0, length] × [−height/2, height/2] in its body frame.

    The body-frame origin is the centre of the left end (x = 0): the hinge of the pendulum, the
    crank pin of the connecting rod. ``nx``, ``ny`` even, so the centre-line nodes at the ends and at
    mid-span exist.
    """
    length: float
    height: float
    nx: int
    ny: int
    material: Material
    n_modes: int

    def __post_init__(self):
        if self.nx % 2 or self.ny % 2:
            raise SettingsError(f"nx and ny must be even (centre-line nodes), got nx={self.nx!r}, "
                                f"ny={self.ny!r}")

    def mesh(self):
        return rectangle_mesh(self.length, self.height, self.nx, self.ny,
                              origin=(0.0, -0.5 * self.height), pattern="alternate")

    def model(self, cache_dir=None, use_cache=True):
        """Free-free ``ModalModel`` (plane stress, ``n_modes`` modes)."""
        return free_free_modes(self.mesh(), self.material, self.n_modes, cache_dir=cache_dir,
                               use_cache=use_cache)

    # node sets: functions of the mesh (a ModalModel or TriMesh), so any solver gets the same ones
    def left_end_nodes(self, mesh):
        """Edge node set at x = 0, ordered by y; uniform weights put its mean at (0, 0)."""
        return edge_nodes(mesh, x=0.0)

    def right_end_nodes(self, mesh):
        """Edge node set at x = length, ordered by y; mean at (length, 0)."""
        return edge_nodes(mesh, x=self.length)

    def centre_node(self, mesh, x):
        """The centre-line node at body-frame x (must be a mesh node)."""
        return nearest_node(mesh, (x, 0.0), tol=1e-9 * self.length)

    def tip_node(self, mesh):
        """Centre node of the right end, (length, 0)."""
        return self.centre_node(mesh, self.length)

    def mid_span_node(self, mesh):
        """Centre node at mid-span, (length/2, 0)."""
        return self.centre_node(mesh, 0.5 * self.length)


@dataclass(frozen=True)
class PendulumFlexible:
    """pendulum-flexible (SPEC §11): hinged at the left end's edge node set, released from
    horizontal (body x along global x) at rest, gravity −y."""
    beam: FlexibleBeam = FlexibleBeam(0.5, 0.02, 100, 4, POLYAMIDE, 10)
    gravity: float = 9.81
    t_end: float = 1.0

    def hinge_nodes(self, mesh):
        return self.beam.left_end_nodes(mesh)

    def tip_node(self, mesh):
        return self.beam.tip_node(mesh)


def SmoothRampDrive(omega=150.0, t_ramp=0.1):
    """Crank angle: ω rises from 0 to ``omega`` over ``t_ramp`` along the quintic smoothstep (C²), then constant."""
    return RampDrive(omega, 0.0, t_ramp, profile="smooth")


@dataclass(frozen=True)
class SliderCrankFlexible:
    """slider-crank-flexible (SPEC §11): crank about the origin, angle from +x; at t = 0 the crank
    lies along +x, the rod (body frame = global frame) spans [r, r + l] on y = 0 and the slider sits
    at x = r + l. No gravity."""
    crank_length: float = 0.15
    crank_mass: float = 0.5
    slider_mass: float = 0.25
    rod: FlexibleBeam = FlexibleBeam(0.30, 0.008, 150, 4, STEEL_ROD, 8)
    drive: RampDrive = SmoothRampDrive()
    t_end: float = 0.5

    @property
    def crank_inertia_pivot(self):
        """Uniform bar about its end: m r² / 3."""
        return self.crank_mass * self.crank_length ** 2 / 3.0

    def crank_pin_nodes(self, mesh):
        return self.rod.left_end_nodes(mesh)

    def slider_nodes(self, mesh):
        return self.rod.right_end_nodes(mesh)

    def mid_span_node(self, mesh):
        return self.rod.mid_span_node(mesh)


# ---- the FNCF systems of these scenarios ------------------------------------------------------------
def pendulum_flexible_system(model, scenario=PendulumFlexible(), form="auto", **body_options):
    """mbs of pendulum-flexible: the beam's left edge node set (uniform weights) joined to ground by a
    revolute joint at the origin, gravity −y, released from horizontal at rest.

    Sensor names: ``tip_deflection`` (body frame), ``tip_position`` (global), ``hinge_reaction`` (the force
    of the joint on the beam), ``energy`` (total)."""
    from fncf_exu import system as fs
    from fncf_exu.items.joint_revolute_2d import RevoluteJoint2D
    from fncf_exu.items.load_mass_proportional import LoadMassProportional
    from fncf_exu.items.markers import MarkerBodyPosition, MarkerSuperElementPosition
    from fncf_exu.items.sensors import SensorEnergy, SensorNodeDeflection, SensorObject, SensorSuperElement

    mbs = fs.MainSystem()
    beam = mbs.AddObject(fs.ObjectFNCF(model, form, **body_options))
    ground = mbs.AddObject(fs.ObjectGround())
    hinge = mbs.AddMarker(MarkerSuperElementPosition(beam, scenario.hinge_nodes(model)))
    pivot = mbs.AddMarker(MarkerBodyPosition(ground, (0.0, 0.0)))
    joint = mbs.AddObject(RevoluteJoint2D((pivot, hinge)))
    mbs.AddLoad(LoadMassProportional(beam, (0.0, -scenario.gravity)))
    tip = scenario.tip_node(model)
    mbs.sensor_names = {
        "tip_deflection": mbs.AddSensor(SensorNodeDeflection(tip, beam)),
        "tip_position": mbs.AddSensor(SensorSuperElement(bodyNumber=beam, meshNodeNumber=tip,
                                                         outputVariableType="Position")),
        "hinge_reaction": mbs.AddSensor(SensorObject(joint)),
        "energy": mbs.AddSensor(SensorEnergy("total")),
    }
    _name_sensors(mbs)
    return mbs


def slider_crank_flexible_system(model, scenario=SliderCrankFlexible(), form="auto", **body_options):
    """mbs of slider-crank-flexible: rigid crank (natural coordinates) about the origin with its angle
    prescribed, the flexible rod joined to the crank pin and to the slider by revolute joints on its end
    node sets, the slider a point mass on a prismatic joint along x.

    Sensor names: ``mid_span_deflection`` (body frame of the rod), ``slider_position`` (global)."""
    from fncf_exu import system as fs
    from fncf_exu.items.joint_prismatic_2d import PrismaticJoint2D
    from fncf_exu.items.joint_revolute_2d import RevoluteJoint2D
    from fncf_exu.items.markers import MarkerBodyPosition, MarkerBodyRigid, MarkerSuperElementPosition
    from fncf_exu.items.sensors import SensorMarker, SensorNodeDeflection

    r, length = scenario.crank_length, scenario.rod.length
    mbs = fs.MainSystem()
    rod = mbs.AddObject(fs.ObjectFNCF(model, form, referencePosition=(r, 0.0), **body_options))
    ground = mbs.AddObject(fs.ObjectGround())
    crank = mbs.AddObject(fs.ObjectRigidBody2D(physicsMass=scenario.crank_mass,
                                               physicsInertia=scenario.crank_mass * r ** 2 / 12.0,
                                               physicsCenterOfMass=(0.5 * r, 0.0)))
    slider = mbs.AddObject(fs.ObjectMassPoint2D(physicsMass=scenario.slider_mass, referencePosition=(r + length, 0.0)))
    g0 = mbs.AddMarker(MarkerBodyPosition(ground, (0.0, 0.0)))
    g_frame = mbs.AddMarker(MarkerBodyRigid(ground, (0.0, 0.0)))
    c0 = mbs.AddMarker(MarkerBodyPosition(crank, (0.0, 0.0)))
    c_pin = mbs.AddMarker(MarkerBodyPosition(crank, (r, 0.0)))
    rod_pin = mbs.AddMarker(MarkerSuperElementPosition(rod, scenario.crank_pin_nodes(model)))
    rod_end = mbs.AddMarker(MarkerSuperElementPosition(rod, scenario.slider_nodes(model)))
    s0 = mbs.AddMarker(MarkerBodyPosition(slider))
    mbs.AddObject(RevoluteJoint2D((g0, c0)))
    mbs.AddObject(fs.PrescribedRotation(scenario.drive, crank))
    mbs.AddObject(RevoluteJoint2D((c_pin, rod_pin)))
    mbs.AddObject(RevoluteJoint2D((rod_end, s0)))
    mbs.AddObject(PrismaticJoint2D((g_frame, s0), axisMarker0=(1.0, 0.0)))
    mbs.sensor_names = {
        "mid_span_deflection": mbs.AddSensor(SensorNodeDeflection(scenario.mid_span_node(model), rod)),
        "slider_position": mbs.AddSensor(SensorMarker(s0, "Position")),
    }
    _name_sensors(mbs)
    return mbs


def _name_sensors(mbs):
    for name, number in mbs.sensor_names.items():
        mbs.sensors[number].name = name
