"""Stress tests: long runs, energy, large steps, high spin, impulsive loads, mode churn.

Each test checks physics or honest behaviour against an independent reference (a closed form, an
independent scalar recursion, Exudyn's FFRF body, the fixed basis), never against a stored output of
the code under test. The CI variants take a few seconds each; ``--runslow`` adds the long ones.

Run:  /tmp/venv/bin/pytest tests/stress -q            (CI variants)
      /tmp/venv/bin/pytest tests/stress -q --runslow -s  (with the long variants and their prints)
"""
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import fncf_exu as fx
import fncf_exu.system as fs
from fncf_exu.solvers.basis import VariableBasis
from fncf_exu.rotor.cases import rotor_cyclic_system
from fncf_exu.errors import SolverDivergenceError
from fncf_exu.rotor.loads import NodalLoad
from fncf_exu.rotor.drive import RotorDrive
from fncf_exu.rotor.mesher import PROBE_NODE
from fncf_exu.app.run import relative_rms

AT_REST = RotorDrive(t_start=100.0, t_full=101.0)        # the frame never turns in these runs
RPM = 2 * np.pi / 60


# ---- helpers ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def model50():
    return fx.rotor_modal_model(50)


def settings_for(dt, t_end, rho=None, cache=None):
    s = fs.time_step_settings(dt, t_end)
    if rho is not None:
        s.timeIntegration.generalizedAlpha.spectralRadius = rho
    if cache is not None:
        s.factorizationCacheSize = cache
    return s


def solve(mbs, s, basis=None, progress=None):
    """(result, error): a SolverDivergenceError is caught and its partial result returned."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")         # scipy's LinAlgWarning on an exploding run
        try:
            return fs.SolveDynamic(mbs, s, basis=basis, progress=progress), None
        except SolverDivergenceError as err:
            return err.partial_result, err


def probe(arrays):
    return arrays["sensor_values"][:, 0, :]


def all_finite(result):
    a = result.arrays()
    return all(np.all(np.isfinite(np.asarray(v, dtype=float))) for v in a.values()) and \
        np.all(np.isfinite(result.delta[:result.completed])) and np.all(np.isfinite(result.delta_dot[:result.completed]))


def modal_energy(result, omega):
    k = result.completed
    return np.sum(0.5 * result.delta_dot[:k] ** 2 + 0.5 * (omega * result.delta[:k]) ** 2, axis=1)


def free_system(model, delta0):
    mbs = fs.MainSystem()
    body = mbs.AddObject(fs.ObjectFNCF(model, "auto", initialModalCoordinates=delta0))
    mbs.AddConstraint(fs.PinnedReference(body))
    mbs.AddConstraint(fs.PrescribedRotation(AT_REST, body))
    mbs.AddSensor(fs.SensorNodeDeflection(PROBE_NODE, body))
    mbs.Assemble()
    return mbs


# ---- 1. long run ------------------------------------------------------------------------------
def _long_run(model, t_end):
    wall = {}
    def progress(step, n_steps, t, w):
        wall[step] = w
    mbs = rotor_cyclic_system(model)
    result, err = solve(mbs, settings_for(1e-4, t_end), VariableBasis(50, threshold_rel=1e-3), progress)
    assert err is None, err
    a = result.arrays()
    assert result.completed == round(t_end / 1e-4)
    res = a["constraint_residual"]
    assert np.all(np.isfinite(res)) and np.max(res) <= 1e-10, np.max(res)
    t, d = a["t"], np.linalg.norm(probe(a), axis=1)
    first = d[t <= 1.0].max()
    per_second = [d[(t > k) & (t <= k + 1)].max() for k in range(int(round(t_end)))]
    assert max(per_second) < 2 * first, (first, per_second)
    # no drift of the constraints: the last second holds as tightly as the first
    assert res[t > t_end - 1].max() <= max(1e-13, 10 * res[t <= 1].max())
    return result, a, first, per_second, wall


def test_long_run_variable_basis_ci(model50):
    """5 s of rotor-cyclic on the default variable basis: constraints ≤ 1e-10 at every step, the
    probe deflection stays below twice the maximum of the first second, and the basis keeps few modes."""
    result, a, first, per_second, _ = _long_run(model50, 5.0)
    print(f"\nlong run 5 s: max|δ| first second {first:.4e} m, per second {np.round(per_second, 7)}, "
          f"max residual {a['constraint_residual'].max():.2e}, mean active {a['n_active'].mean():.2f}")
    assert a["n_active"].mean() < 0.5 * 50


@pytest.mark.slow
def test_long_run_variable_basis_20s(model50):
    """20 s; prints the stepping wall time per simulated second in the first and the last second
    (progress reports come at every 1/20 of the run = every simulated second). Not a timing assertion."""
    result, a, first, per_second, wall = _long_run(model50, 20.0)
    steps = sorted(wall)
    per_s = np.diff([0.0] + [wall[s] for s in steps])
    print(f"\nlong run 20 s: max|δ| first second {first:.4e} m, last second {per_second[-1]:.4e} m, "
          f"max residual {a['constraint_residual'].max():.2e}; wall per simulated second: first "
          f"{per_s[0]:.3f} s, last {per_s[-1]:.3f} s (all: {np.round(per_s, 3)}); info {result.info}")


# ---- 2. energy --------------------------------------------------------------------------------
def scalar_generalized_alpha_energy(omega, q0, h, n, rho):
    """Independent reference: generalized-α (Arnold–Brüls) on q̈ + ω² q = 0, vectorised over modes;
    returns the physical energy ½ v² + ½ ω² q² summed over modes after each step."""
    am, af = (2 * rho - 1) / (rho + 1), rho / (rho + 1)
    g = 0.5 + af - am
    b = 0.25 * (g + 0.5) ** 2
    c = (1 - af) / (1 - am)
    q, v = np.array(q0, float), np.zeros_like(q0, dtype=float)
    qdd = -omega ** 2 * q
    acc = qdd.copy()
    out = np.empty(n)
    for i in range(n):
        qb = q + h * v + h * h * (0.5 - b) * acc
        vb = v + h * (1 - g) * acc
        ab = (af * qdd - am * acc) / (1 - am)
        qdd = -omega ** 2 * (qb + h * h * b * ab) / (1 + omega ** 2 * h * h * b * c)
        acc = ab + c * qdd
        q, v = qb + h * h * b * acc, vb + h * g * acc
        out[i] = np.sum(0.5 * v * v + 0.5 * omega ** 2 * q * q)
    return out


def _free_vibration(model, rho, n_steps=10_000, dt=1e-4):
    delta0 = np.zeros(model.n_modes)
    delta0[:3] = 1e-4
    mbs = free_system(model, delta0)
    result, err = solve(mbs, settings_for(dt, n_steps * dt, rho=rho))
    assert err is None, err
    return mbs, result, delta0


def _kinetic_from_full_coordinates(mbs, result):
    """½ q̇ᵀ M q̇ with the full q̇ rebuilt from δ̇: frame at rest (ρ = [1, 0], ρ̇ = 0, q̇_t = 0), so the
    bilinear constraint γ_k = δ_k ρ gives γ̇_k = δ̇_k ρ."""
    problem = mbs.problem(None)
    lay, body = problem.lay, problem.body
    k = result.completed
    rho = np.zeros(body.r)
    rho[0] = 1.0
    qdot = np.zeros((k, lay.nq))
    qdot[:, lay.delta] = result.delta_dot[:k]
    qdot[:, lay.gamma] = (result.delta_dot[:k, :, None] * rho).reshape(k, -1)
    return 0.5 * np.einsum("ni,ij,nj->n", qdot, problem.mass, qdot)


def test_energy_conserved_rho_099(model50):
    """Free vibration of modes 1–3 (δ = 1e-4 each), frame at rest, no loads, ρ∞ = 0.99, 10⁴ steps of
    1e-4 s: total mechanical energy conserved to ≤ 1e-4 relative.

    With the frame at rest the kinetic energy ½ q̇ᵀ M q̇ equals Σ ½ δ̇_k², because γ̇_k = δ̇_k ρ and
    the γ-block of M is Φᵀ M_FE Φ = I for mass-normalised modes (checked here from the full M), and
    the elastic energy is Σ ½ ω_k² δ_k² (K is diag(ω²) on q_δ). ρ∞ = 0.99 still dissipates a little
    (ω h ≈ 0.19–0.21 for these modes); the loss is reproduced by an independent scalar recursion.
    """
    mbs, result, delta0 = _free_vibration(model50, 0.99)
    omega = model50.omega
    kinetic = _kinetic_from_full_coordinates(mbs, result)
    elastic = np.sum(0.5 * (omega * result.delta[:result.completed]) ** 2, axis=1)
    total = kinetic + elastic
    E0 = np.sum(0.5 * (omega * delta0) ** 2)
    assert np.allclose(kinetic, 0.5 * np.sum(result.delta_dot[:result.completed] ** 2, axis=1), rtol=1e-10, atol=1e-14 * E0)
    drift = np.max(np.abs(total / E0 - 1))
    ref = scalar_generalized_alpha_energy(omega[:3], delta0[:3], 1e-4, 10_000, 0.99)
    print(f"\nenergy ρ∞=0.99: max |E/E0 - 1| = {drift:.3e}, final {total[-1] / E0 - 1:.3e}, "
          f"scalar reference final {ref[-1] / E0 - 1:.3e}")
    assert drift <= 1e-4
    assert np.max(np.abs(total - ref)) <= 1e-8 * E0
    assert np.max(result.arrays()["constraint_residual"]) <= 1e-10


def test_energy_decays_rho_06(model50):
    """ρ∞ = 0.6: the energy decays. Measured: NOT monotonically from step to step — the physical
    energy ½ v² + ½ ω² q² of generalized-α rises by up to ~1e-4 E0 in single steps (the amplification
    matrix is not a contraction in the energy norm); the independent scalar recursion shows the very
    same per-step rises, so this is the method, not the code. What is monotone is the energy averaged
    over windows of 100 steps (≈ 3 periods of mode 1), and every step matches the scalar recursion."""
    mbs, result, delta0 = _free_vibration(model50, 0.6)
    omega = model50.omega
    total = _kinetic_from_full_coordinates(mbs, result) + \
        np.sum(0.5 * (omega * result.delta[:result.completed]) ** 2, axis=1)
    E0 = np.sum(0.5 * (omega * delta0) ** 2)
    ref = scalar_generalized_alpha_energy(omega[:3], delta0[:3], 1e-4, 10_000, 0.6)
    assert np.max(np.abs(total - ref)) <= 1e-8 * E0
    windows = total.reshape(-1, 100).mean(axis=1)
    rises = np.diff(windows) / E0
    step_rise = np.max(np.diff(total)) / E0
    print(f"\nenergy ρ∞=0.6: final E/E0 - 1 = {total[-1] / E0 - 1:.4f}; max single-step rise "
          f"{step_rise:.3e} E0 (scalar reference {np.max(np.diff(ref)) / E0:.3e}); max 100-step-window "
          f"rise {rises.max():.3e} E0")
    assert np.all(rises <= 1e-12)
    assert total[-1] < 0.9 * E0


# ---- 3. large steps ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def cyclic_reference(model50):
    """rotor-cyclic, 1 s, dt = 1e-4, fixed and variable basis: the references for large steps."""
    out = {}
    for name, basis in (("fixed", None), ("variable", VariableBasis(50, threshold_rel=1e-3))):
        result, err = solve(rotor_cyclic_system(model50), settings_for(1e-4, 1.0), basis)
        assert err is None, err
        out[name] = result.arrays()
    return out


def _check_large_step(model, dt, basis_name, ref, t_end=1.0):
    basis = VariableBasis(50, threshold_rel=1e-3) if basis_name == "variable" else None
    result, err = solve(rotor_cyclic_system(model), settings_for(dt, t_end), basis)
    assert all_finite(result), "NaN/inf in the returned arrays"
    a = result.arrays()
    if err is not None:                      # a loud failure must say where
        assert err.step is not None and err.time == pytest.approx(err.step * dt, rel=1e-9)
        assert result.completed == err.step - 1
        return None
    assert result.completed == round(t_end / dt)
    assert np.max(a["constraint_residual"]) <= 1e-10
    d, d_ref = np.linalg.norm(probe(a), axis=1), np.linalg.norm(probe(ref), axis=1)
    assert d.max() <= 3 * d_ref.max() and d.max() >= d_ref.max() / 3, (d.max(), d_ref.max())
    assert a["flexible_energy"].max() <= 3 * ref["flexible_energy"].max()
    stride = int(round(dt / 1e-4))
    err_rms = relative_rms(probe(a), probe(ref)[stride - 1::stride])
    return d.max(), d_ref.max(), err_rms, a["flexible_energy"].max(), ref["flexible_energy"].max()


@pytest.mark.parametrize("basis_name", ["fixed", "variable"])
@pytest.mark.parametrize("dt", [5e-4, 1e-3, 2e-3])
def test_large_steps_complete_or_fail_loudly(model50, cyclic_reference, dt, basis_name):
    """dt up to 2e-3 (mode 50 has ω h ≈ 300): completes with bounded deflection/energy (within 3× of
    the dt = 1e-4 run) and tight constraints, or raises SolverDivergenceError naming step and time;
    never NaN or orders-of-magnitude garbage."""
    out = _check_large_step(model50, dt, basis_name, cyclic_reference[basis_name])
    if out is not None:
        print(f"\nlarge step dt={dt:g} {basis_name}: max|δ| {out[0]:.4e} (dt=1e-4: {out[1]:.4e}), "
              f"rel. RMS vs dt=1e-4 {out[2]:.3e}, max E_flex {out[3]:.4e} (dt=1e-4: {out[4]:.4e})")


@pytest.mark.slow
@pytest.mark.parametrize("basis_name", ["fixed", "variable"])
@pytest.mark.parametrize("rho", [0.0, 0.5, 0.9])
def test_large_steps_slow(model50, basis_name, rho):
    ref, err = solve(rotor_cyclic_system(model50), settings_for(1e-4, 5.0, rho=rho),
                     VariableBasis(50, threshold_rel=1e-3) if basis_name == "variable" else None)
    assert err is None
    ref = ref.arrays()
    for dt in (5e-4, 1e-3, 2e-3):
        basis = VariableBasis(50, threshold_rel=1e-3) if basis_name == "variable" else None
        result, err = solve(rotor_cyclic_system(model50), settings_for(dt, 5.0, rho=rho), basis)
        assert all_finite(result)
        if err is None:
            a = result.arrays()
            assert np.max(a["constraint_residual"]) <= 1e-10
            d, d_ref = np.linalg.norm(probe(a), axis=1).max(), np.linalg.norm(probe(ref), axis=1).max()
            assert d_ref / 3 <= d <= 3 * d_ref
            print(f"\nlarge step 5 s ρ∞={rho} dt={dt:g} {basis_name}: max|δ| {d:.4e} (dt=1e-4 {d_ref:.4e})")


# ---- 4. high speed ----------------------------------------------------------------------------
def spin_softened_static(model, omega, node):
    """Closed form, independent of the integrator: in steady rotation a linear planar modal body obeys
    (Ω² − ω² I) δ = ω² Φᵀ M_FE X (centrifugal load of the undeformed body plus spin softening)."""
    c = model.Phi.T @ (model.mass @ model.nodes.ravel())
    delta = omega ** 2 * c / (model.omega ** 2 - omega ** 2)
    no_softening = omega ** 2 * c / model.omega ** 2
    P = model.Phi[2 * node:2 * node + 2]
    return P @ delta, P @ no_softening


def _steady_radial(model, rpm, t_end=0.3, rho=None):
    drive = RotorDrive(omega_max=rpm * RPM, t_start=0.05, t_full=0.15)
    result, err = solve(rotor_cyclic_system(model, drive=drive, loads=[]), settings_for(1e-4, t_end, rho=rho))
    return result, err, drive


def test_spin_up_1000rpm_centrifugal_deflection_scales_with_omega_squared(model50):
    """No loads, spin-up to 100 and 1000 rpm: the steady radial probe deflection follows the
    spin-softened quasi-static closed form to 1e-3 and scales like ω² (ratio 100 up to softening)."""
    radial = model50.nodes[PROBE_NODE] / np.linalg.norm(model50.nodes[PROBE_NODE])
    steady = {}
    for rpm in (100, 1000):
        result, err, drive = _steady_radial(model50, rpm)
        assert err is None, err
        a = result.arrays()
        assert np.max(a["constraint_residual"]) <= 1e-10
        d = probe(a)[a["t"] > 0.2]
        steady[rpm] = d.mean(axis=0) @ radial
        pred, pred_rigid = spin_softened_static(model50, drive.omega_max, PROBE_NODE)
        print(f"\n{rpm} rpm: steady radial deflection {steady[rpm]:.6e} m, closed form {pred @ radial:.6e} "
              f"(without softening {pred_rigid @ radial:.6e}), rel. diff {steady[rpm] / (pred @ radial) - 1:.2e}, "
              f"max |δ| after spin-up {np.linalg.norm(d, axis=1).max():.4e}")
        assert steady[rpm] == pytest.approx(pred @ radial, rel=1e-3)
    ratio = steady[1000] / steady[100]
    print(f"ratio 1000/100 rpm = {ratio:.5f} (ω² ratio 100)")
    assert ratio == pytest.approx(100.0, rel=2e-3)


@pytest.fixture(scope="module")
def exudyn():
    return pytest.importorskip("exudyn")


def test_1000rpm_matches_exudyn_ffrf(model50, exudyn):
    """rotor-cyclic with a 1000 rpm spin-up, 10 modes, 0.4 s, dt 1e-4: relative RMS probe deflection
    against Exudyn's ObjectFFRFreducedOrder ≤ 1 %."""
    from fncf_exu.bridges.exudyn import run_exudyn_ffrf
    model = model50.truncated(10)
    drive = RotorDrive(omega_max=1000 * RPM)
    mbs = rotor_cyclic_system(model, drive=drive)
    result, err = solve(mbs, settings_for(1e-4, 0.4))
    assert err is None, err
    ours = probe(result.arrays())
    ref = run_exudyn_ffrf(model, drive, mbs.load_list, PROBE_NODE, 1e-4, 0.4)["probe_deflection"]
    diff = relative_rms(ours, ref)
    print(f"\n1000 rpm vs Exudyn FFRF (10 modes, 0.4 s): rel. RMS {diff:.3e}")
    assert diff <= 1e-2


@pytest.mark.slow
def test_1000rpm_vs_exudyn_ffrf_converges_in_dt_over_1s(model50, exudyn):
    """Undamped, 1 s at 1000 rpm. The landed driven step (``corotationalDrive`` off) drifts apart from Exudyn's
    FFRF in phase: 2.84 % relative RMS at dt = 1e-4, 0.74 % at 5e-5, 0.19 % at 2.5e-5 (10 modes), shrinking at
    second order, so not a model difference. The default co-rotational driven step (|θ̇|h ≥ 1.5e-3 here) turns
    with the drive as FFRF's frame does: the two agree to 7.6e-5 at 1e-4 and 6.9e-5 at 5e-5 and 2.5e-5, the same
    at every dt (measured at the end of issue 10's corotational default; the landed figures are those of the
    test's first version)."""
    from fncf_exu.bridges.exudyn import run_exudyn_ffrf
    model = model50.truncated(10)
    drive = RotorDrive(omega_max=1000 * RPM)
    diffs = {True: [], False: []}
    for dt in (1e-4, 5e-5):
        ref = None
        for corotational in (False, True):
            mbs = rotor_cyclic_system(model, drive=drive)
            s = settings_for(dt, 1.0)
            s.timeIntegration.generalizedAlpha.corotationalDrive = corotational
            result, err = solve(mbs, s)
            assert err is None, err
            if ref is None:
                ref = run_exudyn_ffrf(model, drive, mbs.load_list, PROBE_NODE, dt, 1.0)["probe_deflection"]
            diffs[corotational].append(relative_rms(probe(result.arrays()), ref))
    landed, default = diffs[False], diffs[True]
    print(f"\n1000 rpm vs Exudyn FFRF (10 modes, 1 s): landed driven step {landed[0]:.3e} (dt 1e-4), {landed[1]:.3e} "
          f"(5e-5), ratio {landed[0] / landed[1]:.2f}; co-rotational {default[0]:.3e}, {default[1]:.3e}")
    assert landed[0] / landed[1] >= 3.0
    assert landed[1] <= 1e-2
    assert max(default) <= 2e-4
    assert default[1] <= 1.2 * default[0]          # it does not grow with the finer step


def _spin_settings(dt, t_end, rho, project=True):
    """The default scheme (the projection, and the co-rotational step from |θ̇|h ≥ 1.5e-3 on); project=False: the
    landed index-3 scheme."""
    s = settings_for(dt, t_end, rho=rho)
    s.timeIntegration.generalizedAlpha.projectVelocityAcceleration = project
    if not project:
        s.timeIntegration.generalizedAlpha.corotationalDrive = False
    return s


def _bounded_spin(model, rpm, rho, t_end, project=True):
    """Spin-up to ``rpm`` then steady, no load: (result, error, closed-form steady probe deflection)."""
    drive = RotorDrive(omega_max=rpm * RPM, t_start=0.05, t_full=0.15)
    result, err = solve(rotor_cyclic_system(model, drive=drive, loads=[]), _spin_settings(1e-4, t_end, rho, project))
    pred, _ = spin_softened_static(model, drive.omega_max, PROBE_NODE)
    return result, err, pred


def _assert_bounded(result, err, pred, t_end):
    assert err is None, err
    assert all_finite(result)
    a = result.arrays()
    assert result.completed == round(t_end / 1e-4)
    assert np.max(a["constraint_residual"]) <= 1e-10
    assert np.linalg.norm(probe(a), axis=1).max() <= 3 * np.linalg.norm(pred)


# Without the projection (SPEC §10) these grow exponentially: ρ∞ > 1 − 1.46 Ωh. Landed behaviour, 1 mode,
# 1000 rpm, ρ∞ 0.99: stopped by the deflection bound at t = 0.8607 s; 10000 rpm, ρ∞ 0.9: e-folding ≈ 4 ms.
HIGH_SPIN = [(1, 1000, 0.99, 1.2), (1, 1000, 1.0, 1.2), (10, 1000, 0.99, 1.2), (10, 1000, 1.0, 1.2),
             (1, 8000, 0.9, 0.4), (10, 8000, 0.9, 0.4), (1, 10000, 0.9, 0.4), (10, 10000, 0.9, 0.4)]


@pytest.mark.parametrize("modes, rpm, rho, t_end", HIGH_SPIN)
def test_high_spin_stays_bounded(model50, modes, rpm, rho, t_end):
    """Completes with constraints ≤ 1e-10 and the probe within 3× the closed-form steady deflection; the
    same run with the fix switched off diverges (so this variant would fail without it)."""
    model = model50.truncated(modes)
    result, err, pred = _bounded_spin(model, rpm, rho, t_end)
    _assert_bounded(result, err, pred, t_end)
    if modes == 1:
        result, err, _ = _bounded_spin(model, rpm, rho, t_end, project=False)
        assert err is not None and "maximumDeflection" in str(err), err


@pytest.mark.slow
@pytest.mark.parametrize("modes, rpm, rho", [(m, rpm, rho) for m, rpm, rho, _ in HIGH_SPIN])
def test_high_spin_stays_bounded_5s(model50, modes, rpm, rho):
    model = model50.truncated(modes)
    result, err, pred = _bounded_spin(model, rpm, rho, 5.0)
    _assert_bounded(result, err, pred, 5.0)
    a = result.arrays()
    last = probe(a)[a["t"] > 4.5].mean(axis=0)
    print(f"\n{modes} modes {rpm} rpm ρ∞={rho}, 5 s: max |δ| {np.linalg.norm(probe(a), axis=1).max():.4e}, "
          f"steady {np.linalg.norm(last):.6e} (closed form {np.linalg.norm(pred):.6e})")


def test_10000rpm_steady_deflection_matches_closed_form_and_exudyn(model50, exudyn):
    """`fncf-exu run rotor-spin --rpm 10000 --modes 10 --t-end 0.5`: the steady body-frame probe deflection
    (mean over the last 10 %) matches the closed form δ = ω²(Ω² − ω²)⁻¹ΦᵀMX to ≤ 2e-3 and Exudyn's FFRF
    body (same smooth drive, ρ∞, dt) to ≤ 2e-3 (relative, vector norm)."""
    from fncf_exu.app.run import RunOptions, run
    from fncf_exu.bridges.exudyn import run_exudyn_ffrf
    from fncf_exu.rotor.drive import SmoothRotorDrive
    model = model50.truncated(10)
    options = RunOptions(scenario="rotor-spin", rpm=10000, modes=10, t_end=0.5, rerun=False, progress=False)
    _, summary = run(options)
    ours = np.array(summary["steady_deflection_m"])
    assert summary["max_constraint_residual"] <= 1e-10
    pred, _ = spin_softened_static(model, 10000 * RPM, PROBE_NODE)
    drive = SmoothRotorDrive(omega_max=10000 * RPM, t_start=0.0, t_full=0.1)
    ref = run_exudyn_ffrf(model, drive, [], PROBE_NODE, 1e-4, 0.5, spectral_radius=0.9)
    exu = ref["probe_deflection"][ref["t"] >= 0.45].mean(axis=0)
    vs_closed = np.linalg.norm(ours - pred) / np.linalg.norm(pred)
    vs_exudyn = np.linalg.norm(ours - exu) / np.linalg.norm(exu)
    print(f"\n10000 rpm steady deflection {ours} m: vs closed form {vs_closed:.2e}, vs Exudyn FFRF {vs_exudyn:.2e} "
          f"(Exudyn vs closed form {np.linalg.norm(exu - pred) / np.linalg.norm(pred):.2e})")
    assert vs_closed <= 2e-3
    assert vs_exudyn <= 2e-3


# ---- 5. impulsive loads -----------------------------------------------------------------------
BOUNDARY = fx.rotor_mesh().boundary_nodes()


def half_sine(F, t0, width):
    def magnitude(t):
        return F * np.sin(np.pi * (t - t0) / width) if t0 <= t <= t0 + width else 0.0
    return magnitude


pulse_strategy = st.fixed_dictionaries({
    "nodes": st.lists(st.sampled_from(list(map(int, BOUNDARY))), min_size=1, max_size=3, unique=True),
    "log_F": st.floats(-3.0, 3.0),
    "t0": st.floats(0.005, 0.025),
    "width": st.floats(2e-4, 2e-3),
    "angle": st.floats(0.0, 2 * np.pi),
})


def _impulse_case(model, pulses, spin):
    loads = [NodalLoad(p["nodes"], np.full(len(p["nodes"]), 1.0 / len(p["nodes"])),
                       [np.cos(p["angle"]), np.sin(p["angle"])], half_sine(10 ** p["log_F"], p["t0"], p["width"]))
             for p in pulses]
    drive = RotorDrive(omega_max=100 * RPM, t_start=0.03, t_full=0.035) if spin else AT_REST
    basis = VariableBasis(50, threshold_abs=1e-20, threshold_rel=1e-3)
    result, err = solve(rotor_cyclic_system(model, drive=drive, loads=loads), settings_for(1e-4, 0.04), basis)
    assert all_finite(result), "NaN/inf in the results"
    if err is not None:
        assert err.step is not None and err.time is not None and err.residual_norms
        return
    a = result.arrays()
    assert np.max(a["constraint_residual"]) <= 1e-10
    t_first = min(p["t0"] for p in pulses)
    n = a["n_active"]
    before = n[(a["t"] < t_first - 2e-4) & (a["t"] > 1e-3)]
    after = n[a["t"] > t_first + 1e-4]
    assert before.size == 0 or before.max() == 0            # the quiet start dropped every mode
    assert after.max() > 0 and result.info["reactivations"] > 0


@settings(max_examples=10, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(pulses=st.lists(pulse_strategy, min_size=1, max_size=3), spin=st.booleans())
def test_impulsive_loads_converge_or_fail_loudly_and_reactivate(model50, pulses, spin):
    """Random half-sine pulses (1e-3…1e3 N, 0.2–2 ms, random boundary nodes and directions, random
    onset) on a rotor at rest or spinning up after the pulses, default predictive basis with a tiny
    absolute floor: Newton converges or raises SolverDivergenceError, never NaN, and the basis brings
    modes back after the first pulse."""
    _impulse_case(model50, pulses, spin)


@pytest.mark.slow
@settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(pulses=st.lists(pulse_strategy, min_size=1, max_size=4), spin=st.booleans())
def test_impulsive_loads_slow(model50, pulses, spin):
    _impulse_case(model50, pulses, spin)


def test_impulse_variable_basis_energy_matches_fixed(model50):
    """One half-sine pulse of 660 N, 0.4 ms, on three boundary nodes, rotor at rest: after the pulse
    the variable basis carries about the fixed basis' free-vibration energy (within a factor 2) and
    tracks its probe deflection (relative RMS ≤ 20 %).

    Regression: with the package as of 2026-12-12 08:20 the predictive rule woke the modes only once
    the pulse acted and restarted them at δ̇ = ḟ/ω² (backward difference across the onset): 35× the
    fixed-basis energy (2.94 J vs 0.085 J) and a relative RMS error of 2.5. basis.py of 08:25 wakes
    modes one step ahead (f of the coming step) and the test passes."""
    nodes = [803, 455, 212]
    angle = 3.9175016711702146
    load = NodalLoad(nodes, np.full(3, 1 / 3), [np.cos(angle), np.sin(angle)], half_sine(660.0, 0.0153, 4.0855e-4))
    runs = {}
    for name, basis in (("fixed", None), ("variable", VariableBasis(50, threshold_abs=1e-20, threshold_rel=1e-3))):
        result, err = solve(rotor_cyclic_system(model50, drive=AT_REST, loads=[load]), settings_for(1e-4, 0.04), basis)
        assert err is None
        runs[name] = result.arrays()
    e_fixed, e_var = runs["fixed"]["flexible_energy"][-1], runs["variable"]["flexible_energy"][-1]
    err_rms = relative_rms(probe(runs["variable"]), probe(runs["fixed"]))
    print(f"\nimpulse: E_flex after pulse fixed {e_fixed:.4e} J, variable {e_var:.4e} J; rel. RMS {err_rms:.3f}")
    assert 0.5 * e_fixed <= e_var <= 2.0 * e_fixed
    assert err_rms <= 0.2


# ---- 6. mode churn ----------------------------------------------------------------------------
def _churn(model, eps, t_end, fixed):
    churn = dict(threshold_rel=eps, hysteresis=1.0, dwell_periods=0.0)
    out = {}
    for name, kwargs, cache in (("churn", churn, None), ("churn_cache4", churn, 4),
                                ("stable", dict(threshold_rel=eps), None),
                                ("stable_coarse", dict(threshold_rel=min(10 * eps, 0.5)), None)):
        s = settings_for(1e-4, t_end, cache=cache)
        result, err = solve(rotor_cyclic_system(model), s, VariableBasis(50, **kwargs))
        assert err is None, err
        a = result.arrays()
        act = a["active_modes"]
        changes = np.count_nonzero(np.any(act[1:] != act[:-1], axis=1))
        out[name] = dict(result=result, arrays=a, cache_limit=s.factorizationCacheSize,
                         steps_per_change=(act.shape[0] - 1) / max(changes, 1),
                         sets=len({row.tobytes() for row in act}),
                         error=relative_rms(probe(a), probe(fixed)))
    return out


@pytest.fixture(scope="module")
def fixed_1s(cyclic_reference):
    return cyclic_reference["fixed"]


@pytest.mark.parametrize("eps", [1e-4, 1e-2])
def test_mode_churn_stays_accurate_and_bounded(model50, fixed_1s, eps):
    """hysteresis = 1, dwell_periods = 0: the active set changes every few steps. Compared with the
    fixed 50-mode basis (relative RMS probe deflection), the churning run stays within 1.5× the error
    of the stable (default hysteresis/dwell) runs at the same threshold or at 10× it; the
    factorisation cache stays at or below its limit (64, and 4 when set so — with identical results),
    constraints hold, and the discarded energy stays within the basis' own bound."""
    out = _churn(model50, eps, 1.0, fixed_1s)
    c = out["churn"]
    print(f"\nchurn ε={eps:g}: a set change every {c['steps_per_change']:.1f} steps, {c['sets']} distinct sets, "
          f"mean active {c['arrays']['n_active'].mean():.2f}, error {c['error']:.3e}; stable ε error "
          f"{out['stable']['error']:.3e} ({out['stable']['steps_per_change']:.1f} steps/change), stable 10ε "
          f"error {out['stable_coarse']['error']:.3e}; cache size {c['result'].info['factorization_cache_size']} "
          f"(limit 4: {out['churn_cache4']['result'].info['factorization_cache_size']}, factorizations "
          f"{c['result'].info['factorizations']} / {out['churn_cache4']['result'].info['factorizations']})")
    assert c["steps_per_change"] <= 15, "precondition: these settings should churn"
    bound = 1.5 * max(out["stable"]["error"], out["stable_coarse"]["error"])
    assert c["error"] <= bound
    for name in ("churn", "churn_cache4"):
        run = out[name]
        info = run["result"].info
        assert info["factorization_cache_size"] <= run["cache_limit"]
        assert np.max(run["arrays"]["constraint_residual"]) <= 1e-10
        assert info["discarded_energy"] <= info["discard_bound"] + 1e-15
    # the cache bound changes the cost, not the answer
    assert relative_rms(probe(out["churn_cache4"]["arrays"]), probe(c["arrays"])) <= 1e-8
    assert np.array_equal(out["churn_cache4"]["arrays"]["active_modes"], c["arrays"]["active_modes"])


@pytest.mark.slow
def test_mode_churn_many_sets_long(model50):
    """ε = 1e-5 over 3 s: hundreds of distinct active sets, far beyond the 64-entry caches."""
    fixed, err = solve(rotor_cyclic_system(model50), settings_for(1e-4, 3.0))
    assert err is None
    out = _churn(model50, 1e-5, 3.0, fixed.arrays())
    c = out["churn"]
    print(f"\nchurn ε=1e-5, 3 s: {c['sets']} sets, every {c['steps_per_change']:.1f} steps, error {c['error']:.3e}, "
          f"stable {out['stable']['error']:.3e}, stable 10ε {out['stable_coarse']['error']:.3e}, "
          f"info {c['result'].info}")
    assert c["sets"] > 64
    assert c["result"].info["factorization_cache_size"] <= 64
    assert c["error"] <= 1.5 * max(out["stable"]["error"], out["stable_coarse"]["error"])
