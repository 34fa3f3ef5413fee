"""sphere-impact: one sphere dropped onto the tip of a horizontal, resting, pinned paddle (SPEC §13's test of a
two-way scheme). The paddle's apparent mass at the contact (~5 g) is below the sphere's (32.9 g)."""
import math
from dataclasses import dataclass

import numpy as np

from fncf_exu.coupling.fncf_structure import FNCFStructure
from fncf_exu.rotor.drum import DrumSettings
from fncf_exu.rotor.mesher import RotorGeometry, rotor_mesh
from fncf_exu.rotor.two_way import CoupledDrum

DROP_HEIGHT = 0.05          # gap between the sphere and the paddle's top face [m]
TIP_OFFSET = 0.5            # contact point this many sphere radii in from the flat tip


@dataclass(frozen=True)
class HeldDrive:
    """θ(t) = θ₀: the drive holds the rotor at rest."""
    theta0: float = 0.0

    def angle(self, t):
        return self.theta0

    def angular_velocity(self, t):
        return 0.0

    def angular_acceleration(self, t):
        return 0.0


def impact_scene(geometry=None, settings=None, drop_height=DROP_HEIGHT):
    """(drive, sphere start position (1, 2), the contact point's body-frame x) with paddle 0 along +x."""
    g = geometry or RotorGeometry()
    s = settings or DrumSettings()
    theta0 = -math.radians(g.paddle_angles_deg[0])
    x = g.paddle_radius - TIP_OFFSET * s.sphere_radius
    y = 0.5 * g.paddle_width + s.sphere_radius + drop_height
    return HeldDrive(theta0), np.array([[x, y]]), x


def sphere_impact(model, coupling, dem_dt=1e-4, t_end=0.2, damping_ratio=0.02, settings=None, geometry=None,
                  drop_height=DROP_HEIGHT, every=1):
    """Run the impact; returns (CoupledDrum, time series dict). Rotor shapes have elasticity and friction 1, so
    the contact has the sphere's (pymunk multiplies them)."""
    geometry = geometry or RotorGeometry()
    settings = settings or DrumSettings(n_spheres=1, dem_dt=dem_dt)
    drive, start, _ = impact_scene(geometry, settings, drop_height)
    structure = FNCFStructure(model, drive, dem_dt, damping_ratio, t_end=t_end)
    drum = CoupledDrum(settings, structure, rotor_mesh(geometry), geometry, start, coupling, wall=False,
                       rotor_contact=(1.0, 1.0))
    series = {k: [] for k in ("t", "sphere_position", "sphere_velocity", "tip_deflection", "structure_impulse",
                              "sphere_rotor_impulse", "sphere_momentum_change")}
    tip = _tip_node(model, geometry)
    m, g = settings.sphere_mass, drum.gravity

    def record(d):
        pos, vel, _ = d.sphere_states()
        series["t"].append(d.t)
        series["sphere_position"].append(pos[0])
        series["sphere_velocity"].append(vel[0])
        series["tip_deflection"].append(structure.node_deflection(tip) if coupling != "rigid" else np.zeros(2))

    record(drum)
    n_end = int(round(t_end / dem_dt))
    while drum.n_steps < n_end:
        v_before = drum.sphere_states()[1][0]
        points, impulses = drum.step()
        v_after = drum.sphere_states()[1][0]
        series["structure_impulse"].append(drum.last_structure_impulse.copy())
        series["sphere_rotor_impulse"].append(-impulses.sum(axis=0) if len(impulses) else np.zeros(2))
        series["sphere_momentum_change"].append(m * (v_after - v_before - g * dem_dt))
        if drum.n_steps % every == 0:
            record(drum)
    return drum, {k: np.array(v) for k, v in series.items()}, tip


def _tip_node(model, geometry):
    """The node nearest the top face of paddle 0's flat tip corner on the leading side."""
    from fncf_exu.rotor.mesher import paddle_corners
    corner = paddle_corners(geometry, 0)[1]
    return int(np.argmin(np.linalg.norm(model.nodes - corner, axis=1)))


def impact_measures(series, settings=None, drop_height=DROP_HEIGHT):
    """Effective restitution of the first rebound (the sphere's vertical velocity leaving / arriving) and the
    largest tip deflection."""
    v = series["sphere_velocity"][:, 1]
    down = np.flatnonzero(v < 0)
    hit = int(np.argmax(np.diff(v) > 0)) if np.any(np.diff(v) > 0) else None
    e = None
    if hit is not None:
        v_in = -v[hit]
        after = v[hit + 1:]
        up = after[after > 0]
        e = float(np.max(up) / v_in) if up.size and v_in > 0 else 0.0
    return {"effective_restitution": e,
            "tip_deflection_max_m": float(np.max(np.linalg.norm(series["tip_deflection"], axis=1))),
            "impact_velocity_m_s": float(-v[hit]) if hit is not None else None, "falling_samples": int(down.size)}
