"""The velocity/acceleration projection of SPEC §10 and the co-rotational driven frame
(generalizedAlpha.corotationalDrive, from |θ̇|h ≥ corotationalDriveThreshold = 1.5e-3 on): with the default settings
(the map tool's "default" scheme) the one-step map is stable at any spin below the critical speed, ρ∞ and dt;
the landed scheme is not, nor is the projection alone at 10 modes and Ωh ≥ 0.5 or for the 3d tilt pair (its
growth 0.166 (Ωh)³ per step at ρ∞ 0 is why the threshold sits at 1.5e-3), so the map sees each instability; and a free spin
keeps its angular velocity."""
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
        10: [(2.5e-5, 1000), (2.5e-5, 15000), (1e-4, 1000), (1e-4, 15000), (1e-3, 1000), (1e-3, 5000),
             (1e-3, 15000)]}


@pytest.mark.parametrize("modes", [1, 10])
def test_projected_map_stable_compact(smap, rotor10, modes):
    """Coarse grid over 100–15000 rpm × ρ∞ {0, 0.5, 0.9, 0.99, 1} × dt {2.5e-5, 1e-4, 1e-3}: radius ≤ 1 + 1e-9.
    (Above the first critical speed, 18 300 rpm, the spinning body is physically unstable: see below.)"""
    model = rotor10.truncated(modes)
    worst = 0.0
    for dt, rpm in GRID[modes]:
        for rho in (0.0, 0.5, 0.9, 0.99, 1.0):
            r = smap["spectral_radius"](model, "compact", rpm, rho, dt, scheme="default")
            worst = max(worst, r)
            assert r <= 1 + 1e-9, (rpm, rho, dt, r)
    print(f"\ncompact, {modes} modes: max radius − 1 = {worst - 1:.3e}")


def test_10_modes_large_step_needs_the_corotational_drive(smap, rotor10):
    """10 modes, dt 1e-3, 5000 rpm (Ωh 0.52), ρ∞ 0.9: the projection alone has radius 1.31 (the landed scheme
    1.47); in the frame turning at the drive's θ̇ the constraint directions do not turn and the radius is ≤ 1."""
    alone = smap["spectral_radius"](rotor10, "compact", 5000, 0.9, 1e-3, scheme="projection")
    r = smap["spectral_radius"](rotor10, "compact", 5000, 0.9, 1e-3, scheme="default")
    print(f"\n10 modes, 5000 rpm, dt 1e-3: projection alone r − 1 = {alone - 1:.3e}, co-rotational {r - 1:.3e}")
    assert alone > 1.3
    assert r <= 1 + 1e-9


@pytest.mark.parametrize("rpm, dt, expected", [(100, 1e-4, "projection"), (142, 1e-4, "projection"),
                                                (145, 1e-4, "corotational"), (1000, 2.5e-5, "corotational")])
def test_default_takes_the_corotational_step_from_the_threshold_on(smap, rotor10, rpm, dt, expected):
    """The default settings step bit for bit like the projection alone below |θ̇|h = 1.5e-3 (Ωh 1.487e-3 at
    142 rpm) and like the co-rotational scheme from it on (1.518e-3 at 145 rpm), and the two differ there."""
    from fncf_exu.solvers.generalized_alpha import State
    model = rotor10.truncated(1)
    out = {}
    for scheme in ("default", "projection", "corotational"):
        solver, problem, state = smap["steady_spin_problem"](model, "compact", rpm, 0.9, dt, scheme=scheme)
        kick = State(0.0, state.q, state.v * (1 + 1e-3), state.a, state.acc, state.lam)   # off the fixed point
        out[scheme] = solver.step(problem, kick, dt, t1=dt).v
    other = "corotational" if expected == "projection" else "projection"
    assert np.array_equal(out["default"], out[expected])
    assert not np.allclose(out["default"], out[other], rtol=0, atol=1e-14 * np.abs(out[other]).max())


def test_corotational_drive_damps_like_scalar_generalized_alpha(smap, rotor10):
    """1 mode, compact, 1000 rpm, dt 1e-4: in the frame turning at the drive's θ̇ the map's flexible pair has the
    modulus of generalized-α on the scalar oscillator of the spin-softened frequency √(ω² − Ω²) (an independent
    recursion, this file), where the projection alone adds damping ∝ Ω²h⁴ (SPEC §10)."""
    model = rotor10.truncated(1)
    dt = 1e-4
    for rho in (0.5, 0.9, 0.99):
        nu = np.sqrt(model.omega[0] ** 2 - (1000 * RPM) ** 2)
        ref = _scalar_pair_modulus(nu, dt, rho)
        got = {}
        for scheme in ("corotational", "projection"):
            solver, problem, state = smap["steady_spin_problem"](model, "compact", 1000, rho, dt, scheme=scheme)
            w = np.linalg.eigvals(smap["one_step_jacobian"](solver, problem, state, dt))
            got[scheme] = np.max(np.abs(w[np.abs(w.imag) > 1e-6]))
        print(f"\nρ∞ {rho}: |z| − 1 scalar {ref - 1:.4e}, co-rotational {got['corotational'] - 1:.4e}, "
              f"projection alone {got['projection'] - 1:.4e}")
        assert abs(got["corotational"] - ref) <= 1e-3 * (1 - ref)
        assert got["projection"] < ref - 0.1 * (1 - ref) or rho < 0.9   # the projection's extra damping shows


def _scalar_pair_modulus(nu, h, rho):
    """|z| of the oscillating pair of Arnold–Brüls generalized-α on ẍ + ν²x = 0 (state x, ẋ, ẍ, acc)."""
    from fncf_exu.solvers.generalized_alpha import GeneralizedAlphaSettings
    am, af, g, b = GeneralizedAlphaSettings(spectralRadius=rho).coefficients()
    c = (1 - af) / (1 - am)
    J = np.zeros((4, 4))
    for j, (x, v, a, acc) in enumerate(np.eye(4)):
        base = (af * a - am * acc) / (1 - am)
        xb = x + h * v + h * h * ((0.5 - b) * acc + b * base)
        a1 = -nu ** 2 * xb / (1 + nu ** 2 * h * h * b * c)
        acc1 = base + c * a1
        J[:, j] = [xb + h * h * b * c * a1, v + h * ((1 - g) * acc + g * acc1), a1, acc1]
    w = np.linalg.eigvals(J)
    return np.max(np.abs(w[np.abs(w.imag) > 1e-12]))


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


def test_projected_map_3d_stable(smap, rotor10):
    """3d form, 1 mode: the in-plane block of the map (what a planar scene excites) and the out-of-plane tilt
    block are stable. The projection alone splits the tilt pair's double eigenvalue radially (∝ h³: +4.8e-8 at
    1000 rpm, ρ∞ 0.99, dt 1e-4); in the frame turning at the drive's θ̇ the pair is not split."""
    model = rotor10.truncated(1)
    alone = smap["spectral_radius_3d_split"](model, 1000, 0.99, 1e-4, scheme="projection")[1]
    assert alone > 1 + 1e-8
    for rpm, rho, dt in ((1000, 0.99, 1e-4), (8000, 0.9, 1e-4), (1000, 1.0, 1e-4), (15000, 0.5, 1e-3),
                         (5000, 0.9, 1e-3), (1000, 0.9, 2.5e-5), (100, 0.99, 1e-4), (142, 0.0, 1e-4)):   # 142: just below the threshold
        inplane, tilt = smap["spectral_radius_3d_split"](model, rpm, rho, dt, scheme="default")
        print(f"\n3d {rpm} rpm ρ∞ {rho} dt {dt:g}: in-plane r − 1 = {inplane - 1:.2e}, tilt r − 1 = {tilt - 1:.2e}")
        assert inplane <= 1 + 1e-9
        assert tilt <= 1 + 1e-9


@pytest.mark.slow
def test_projected_map_3d_10_modes_large_step(smap, rotor10):
    """3d form, 10 modes, dt 1e-3, 5000 rpm (Ωh 0.52), ρ∞ 0.9: the whole map (in-plane and tilt) is stable."""
    r = smap["spectral_radius"](rotor10, "3d", 5000, 0.9, 1e-3, scheme="default")
    print(f"\n3d, 10 modes, 5000 rpm, dt 1e-3: r − 1 = {r - 1:.3e}")
    assert r <= 1 + 1e-9


def test_free_spin_rho1_keeps_spin(free, rotor10):
    """Free FNCF spin (no drive, no load) at ρ∞ = 1, 1000 rpm, 0.2 s, from its steady deflection: ω is kept
    to ≤ 1e-9 relative."""
    w, result = free["fncf_free_spin"](rotor10, 1000, 1.0, 1e-4, 0.2)
    assert abs(1 - w / (1000 * RPM)) <= 1e-9, w
    assert np.max(result.arrays()["constraint_residual"]) <= 1e-10
