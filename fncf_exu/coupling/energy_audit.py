"""The energy books of a coupled DEM–structure run (SPEC §13).

drive work + pymunk's gravity-integration gain = Δ(sphere kinetic + potential) + Δ(structure kinetic + strain)
+ DEM contact dissipation + structural damping dissipation + residual.

* DEM contact dissipation is summed per contact from pymunk's own impulses: −J·(v̄_A − v̄_B) at the contact point,
  v̄ the mean of the velocities before and after the impulses (exact for the impulse solver, several contacts
  per body included, because the kinetic energy is quadratic in the velocities).
* pymunk's semi-implicit Euler moves a body with the velocity of the previous step and then adds g·dt: every
  dynamic sphere gains ½ m |g|² dt² per step that no contact or drive supplies (a sphere at rest on the floor
  loses it again in the contact). It is booked as its own, closed-form term.
* What is left, the residual, is the energy the coupling scheme creates (< 0) or loses (> 0), plus pymunk's
  position correction (positions moved without velocity).
"""
from dataclasses import dataclass, field

import numpy as np

TERMS = ("drive_work_j", "gravity_integration_j", "sphere_kinetic_j", "sphere_potential_j", "structure_kinetic_j",
         "structure_strain_j", "dem_dissipation_j", "damping_dissipation_j", "residual_j")


def contact_dissipation(impulse_a, point, vel_a_pre, vel_a_post, vel_b_pre, vel_b_post):
    """Energy dissipated by contacts (scalar): impulses (k, 2) on body A at points (k, 2); the velocities of
    A's and B's material points there before and after the impulses, (k, 2) each."""
    va = 0.5 * (vel_a_pre + vel_a_post)
    vb = 0.5 * (vel_b_pre + vel_b_post)
    return float(-np.sum(impulse_a * (va - vb)))


def point_velocity(v_cog, omega, cog, point):
    """(k, 2) rigid-body velocity at ``point`` of bodies with cog velocity (k, 2), ω (k,) and cog (k, 2)."""
    r = point - cog
    return v_cog + omega[:, None] * np.column_stack([-r[:, 1], r[:, 0]])


@dataclass
class EnergyBooks:
    """Time series of the books (recorded by the run) and their summary."""
    t: list = field(default_factory=list)
    rows: list = field(default_factory=list)       # one tuple of TERMS[:-1] values per record

    def record(self, t, drive_work, gravity, sphere_ke, sphere_pe, structure_ke, structure_strain, dem, damping):
        self.t.append(float(t))
        self.rows.append((drive_work, gravity, sphere_ke, sphere_pe, structure_ke, structure_strain, dem, damping))

    def arrays(self):
        """{term: (N,) array}; energies are cumulative from the first record (t = 0)."""
        a = np.array(self.rows, dtype=float).reshape(-1, 8)
        out = {"t": np.array(self.t)}
        for k, name in enumerate(TERMS[:-1]):
            out[name] = a[:, k]
        out["residual_j"] = residual(out)
        return out

    def summary(self, reference_energy=None, reference_name=None):
        a = self.arrays()
        if a["t"].size == 0:
            return {}
        d = {name: float(a[name][-1] - (a[name][0] if name in STATES else 0.0)) for name in TERMS}
        d = {("delta_" + k if k in STATES else k): v for k, v in d.items()}
        d["residual_max_abs_j"] = float(np.max(np.abs(a["residual_j"])))
        if reference_energy:
            d["reference"] = reference_name
            d["reference_energy_j"] = float(reference_energy)
            d["residual_rel"] = d["residual_j"] / reference_energy
            d["residual_max_abs_rel"] = d["residual_max_abs_j"] / reference_energy
        d["sign"] = "residual < 0: energy created by the scheme; > 0: lost"
        return d


STATES = ("sphere_kinetic_j", "sphere_potential_j", "structure_kinetic_j", "structure_strain_j")


def residual(a):
    """Supplied minus stored minus dissipated, cumulative from the first record."""
    stored = sum(a[k] - a[k][0] for k in STATES)
    return a["drive_work_j"] + a["gravity_integration_j"] - stored - a["dem_dissipation_j"] - a["damping_dissipation_j"]
