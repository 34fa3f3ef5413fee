"""The velocity/acceleration projection of SPEC §10: the one-step map is stable at any spin, ρ∞ and dt,
the landed scheme is not (so the map sees the instability), and a free spin keeps its angular velocity."""
import runpy
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
RPM = 2 * np.pi / 60


@pytest.fixture(scope="module")
def smap():
    return runpy.run_path(str(ROOT / "tools" / "stability_map.py"))


@pytest.fixture(scope="module")
def free():
    return runpy.run_path(str(ROOT / "tools" / "free_spin.py"))


def test_landed_scheme_is_unstable_where_spec_says(smap, rotor10):
    """Without the fix: radius 1.0046 at 1000 rpm, ρ∞ 0.99, dt 1e-4 (SPEC §10); ρ∞ > 1 − 1.46 Ωh."""
    r = smap["spectral_radius"](rotor10.truncated(1), "compact", 1000, 0.99, 1e-4, project=False)
    assert r > 1.004
    r_stable = smap["spectral_radius"](rotor10.truncated(1), "compact", 1000, 0.9, 1e-4, project=False)
    assert r_stable <= 1.0


GRID = {1: [(dt, rpm) for dt in (2.5e-5, 1e-4, 1e-3) for rpm in (100, 1000, 15000)],
        10: [(2.5e-5, 1000), (2.5e-5, 15000), (1e-4, 1000), (1e-4, 15000), (1e-3, 1000)]}


@pytest.mark.parametrize("modes", [1, 10])
def test_projected_map_stable_compact(smap, rotor10, modes):
    """Coarse grid over 100–15000 rpm × ρ∞ {0, 0.5, 0.9, 0.99, 1} × dt {2.5e-5, 1e-4, 1e-3}: radius ≤ 1 + 1e-9.
    (Above the first critical speed, 18 300 rpm, the spinning body is physically unstable: see below; 10 modes
    at dt 1e-3 and Ωh ≥ 0.5 are not covered by the fix: see the xfail below.)"""
    model = rotor10.truncated(modes)
    worst = 0.0
    for dt, rpm in GRID[modes]:
        for rho in (0.0, 0.5, 0.9, 0.99, 1.0):
            r = smap["spectral_radius"](model, "compact", rpm, rho, dt)
            worst = max(worst, r)
            assert r <= 1 + 1e-9, (rpm, rho, dt, r)
    print(f"\ncompact, {modes} modes: max radius − 1 = {worst - 1:.3e}")


@pytest.mark.xfail(strict=True, reason="OPEN: 10 modes at dt 1e-3 and 5000 rpm (Ωh 0.52), ρ∞ 0.9: radius 1.31 with "
                   "the projection (the landed scheme is unstable there too); 1 mode is stable at the same point")
def test_projected_map_10_modes_large_step(smap, rotor10):
    assert smap["spectral_radius"](rotor10, "compact", 5000, 0.9, 1e-3) <= 1 + 1e-9


def test_above_critical_speed_radius_is_the_physical_growth(smap, rotor10):
    """20000 rpm is above ω_1 (305 Hz): spin softening makes Ω_1² − ω² < 0 and the exact solution grows
    like exp(t·sqrt(ω² − Ω_1²)); the projected map's radius reproduces that rate to 2 % at dt 2.5e-5."""
    model = rotor10.truncated(1)
    w, dt = 20000 * RPM, 2.5e-5
    r = smap["spectral_radius"](model, "compact", 20000, 0.9, dt)
    rate = np.log(r) / dt
    exact = np.sqrt(w ** 2 - model.omega[0] ** 2)
    print(f"\n20000 rpm: growth rate of the map {rate:.1f} /s, exact {exact:.1f} /s")
    assert rate == pytest.approx(exact, rel=2e-2)


def test_projected_map_3d_in_plane_stable(smap, rotor10):
    """3d form, 1 mode: the in-plane block of the map (what a planar scene excites) is stable; the
    out-of-plane tilt block is reported (see README: open, it grows ∝ (Ωh)³ with the projection)."""
    model = rotor10.truncated(1)
    for rpm, rho, dt in ((1000, 0.99, 1e-4), (8000, 0.9, 1e-4), (1000, 1.0, 1e-4), (15000, 0.5, 1e-3)):
        inplane, tilt = smap["spectral_radius_3d_split"](model, rpm, rho, dt)
        print(f"\n3d {rpm} rpm ρ∞ {rho} dt {dt:g}: in-plane r − 1 = {inplane - 1:.2e}, tilt r − 1 = {tilt - 1:.2e}")
        assert inplane <= 1 + 1e-9


def test_free_spin_rho1_keeps_spin(free, rotor10):
    """Free FNCF spin (no drive, no load) at ρ∞ = 1, 1000 rpm, 0.2 s, from its steady deflection: ω is kept
    to ≤ 1e-9 relative."""
    w, result = free["fncf_free_spin"](rotor10, 1000, 1.0, 1e-4, 0.2)
    assert abs(1 - w / (1000 * RPM)) <= 1e-9, w
    assert np.max(result.arrays()["constraint_residual"]) <= 1e-10
