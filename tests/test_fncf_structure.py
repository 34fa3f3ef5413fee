"""The step-by-step solver (DynamicSolver) and the FNCF-backed two-way structure (FNCFStructure), against
SolveDynamic and against the independent ModalStructure (exact damped propagator, another formulation)."""
import numpy as np
import pytest

from fncf_exu import system as fs
from fncf_exu.coupling.fncf_structure import FNCFStructure
from fncf_exu.coupling.modal_structure import ModalStructure
from fncf_exu.errors import LoadError, SettingsError
from fncf_exu.items.ramp_drive import ConstantSpin
from fncf_exu.rotor.cases import rotor_cyclic_system
from fncf_exu.rotor.drive import RotorDrive
from fncf_exu.solvers.basis import VariableBasis
from fncf_exu.system.stepper import DynamicSolver

SPIN = ConstantSpin(10.0)
T, T_HIT, T_PULSE = 0.004, 0.001, 0.001
MODAL = 0.02 * np.array([1.0, -1.0, 1.0, -1.0])


@pytest.fixture(scope="module")
def rotor4(rotor50):
    return rotor50.truncated(4)          # ω·dt ≤ 0.52 at dt 1e-4: every mode resolved by both integrators


def _force(t):
    """A smooth modal force pulse (sin², 1 ms)."""
    if not T_HIT <= t <= T_HIT + T_PULSE:
        return 0.0 * MODAL
    return 100.0 * MODAL * np.sin(np.pi * (t - T_HIT) / T_PULSE) ** 2


def _run(structure, dt, kind, fncf):
    n, n_hit = int(round(T / dt)), int(round(T_HIT / dt))
    for k in range(n):
        if kind == "impulse" and k == n_hit:
            structure.apply_impulse(MODAL, 0.01)
        if kind == "force":
            # each integrator takes the load where it samples it: generalized-α at the step's end, the exact
            # propagator as a constant over the step (its midpoint value)
            structure.apply_force(_force((k + 1) * dt) if fncf else _force((k + 0.5) * dt), 0.0)
        structure.advance()
    return structure


def _pair(model, dt, kind):
    f = FNCFStructure(model, SPIN, dt, 0.02, low_mode_limit=np.inf, t_end=T)
    e0 = f.energy()
    m = ModalStructure(model, SPIN, dt, 0.02, low_mode_limit=np.inf)
    m.q = f.q.copy()                     # the same static start (centrifugal deflection)
    return _run(f, dt, kind, True), _run(m, dt, kind, False), e0


@pytest.mark.parametrize("kind", ["impulse", "force"])
def test_agrees_with_modal_structure_at_second_order_on_a_spinning_rotor(rotor4, kind):
    """|q_FNCF − q_Modal| at t = 4 ms, relative to |q|: ratio ≈ 4 per halving of dt. (ModalStructure holds its spin
    terms over a step: its own error is first order but 100× smaller here; FNCF's dominates the difference.)"""
    diffs, drive = [], []
    for dt in (1e-4, 5e-5, 2.5e-5):
        f, m, _ = _pair(rotor4, dt, kind)
        diffs.append(np.max(np.abs(f.q - m.q)) / np.max(np.abs(m.q)))
        drive.append((f.drive_work, m.drive_work))
    ratios = np.array(diffs[:-1]) / np.array(diffs[1:])
    assert diffs[-1] < 0.02
    assert np.all((ratios > 3.3) & (ratios < 4.7)), (diffs, ratios)
    # the drive work of the two formulations agrees too (independent: λ c_t there, angular momentum here)
    fw, mw = drive[-1]
    assert abs(fw - mw) <= 0.01 * max(abs(mw), 1e-300) + 1e-12


@pytest.mark.parametrize("kind", ["impulse", "force"])
def test_energy_books_close_at_rho_one(rotor4, kind):
    """ΔE = drive work + impulse and load work − damping dissipation − numerical dissipation; at ρ∞ = 1 the last
    vanishes with dt (second order), at ρ∞ = 0.9 it does not."""
    numerical = []
    for dt in (5e-5, 2.5e-5):
        f, _, e0 = _pair(rotor4, dt, kind)
        scale = f.damping_dissipation            # the flexible energy scale (the impulse's moment works on the drive)
        assert scale > 0 and f.impulse_work + f.load_work > scale
        numerical.append(abs(f.numerical_dissipation(e0)) / scale)
    assert numerical[-1] < 1e-6
    assert numerical[1] < 0.6 * numerical[0]       # measured: order 2 for the force, ≈ 1 for the impulse + moment
    f = FNCFStructure(rotor4, SPIN, 5e-5, 0.02, low_mode_limit=np.inf, t_end=T, spectral_radius=0.9)
    e0 = f.energy()
    _run(f, 5e-5, kind, True)
    assert f.numerical_dissipation(e0) > 100 * numerical[0] * f.damping_dissipation


def test_drive_work_of_a_spin_up_is_the_energy_gained(rotor4):
    """Undamped, no contacts: the drive constraint's work λ c_t equals T + V gained (and T ≈ ½ J ω²). The C² ramp:
    the linear one's kinks make λ jump at a step point, an O(h) error of the trapezoid (8e-5 J here)."""
    f = FNCFStructure(rotor4, RotorDrive(t_start=0.0, t_full=0.05, profile="smooth"), 1e-4, 0.0, t_end=0.08)
    e0 = f.energy()
    for _ in range(800):
        f.advance()
    assert f.drive_work == pytest.approx(f.energy() - e0, rel=1e-6)
    J = ModalStructure(rotor4, RotorDrive(), 1e-4).J0
    assert f.energy() == pytest.approx(0.5 * J * RotorDrive().omega_max ** 2, rel=1e-3)


def test_impulse_is_the_generalized_impulse_of_the_world_impulses(rotor4, rng):
    """World impulses j at nodes: the solver takes Bᵀj (positions are linear in q) and the jump satisfies
    M Δq̇ + C_qᵀ μ = Bᵀj and C_q Δq̇ = 0 to round-off; the pinned, driven body's modes jump by Φᵀ Aᵀ j."""
    f = FNCFStructure(rotor4, SPIN, 1e-4, 0.02, low_mode_limit=np.inf, t_end=0.01)
    for _ in range(7):
        f.advance()
    s, mbs = f.solver, f.mbs
    obj = mbs.objects[f.body]
    nodes = np.array([3, 40, 41])
    j = rng.normal(size=(3, 2)) * 1e-2
    lay = obj.body.layout(None)
    B = obj.body.global_load_vector(lay, nodes, j)               # Bᵀ j of the body
    g = np.zeros(mbs.full.nq)
    g[mbs.coordinate_index(f.body)] = B
    q, v0 = s.q.copy(), s.v.copy()
    mu, _ = s.ApplyImpulse(g)
    dv = s.v - v0
    A = s.problem.arrays
    C = A.constraint_jacobian(s.function_values(), q)
    scale = np.max(np.abs(g))
    assert np.max(np.abs(s.problem.mass @ dv + C.T @ mu[A.keep_c] - g[A.keep_q])) <= 1e-12 * scale
    assert np.max(np.abs(C @ dv)) <= 1e-12 * scale
    R = np.array([[np.cos(f.theta()), -np.sin(f.theta())], [np.sin(f.theta()), np.cos(f.theta())]])
    modal = f.modal_impulse(nodes, j @ R)
    assert np.max(np.abs(dv[s.problem.lay.delta] - modal)) <= 1e-10 * np.max(np.abs(modal))
    # LoadBodyExternal's (F, τ, f) of the same impulses moves the body the same way (its virtual work is theirs)
    x = mbs.objects[f.body].body.positions(lay, s.full_vector(q)[mbs.coordinate_index(f.body)])[nodes]
    tau = float(np.sum(x[:, 0] * j[:, 1] - x[:, 1] * j[:, 0]))
    g2 = f.load.generalized(mbs, s.full_vector(q), f.load.values(j.sum(axis=0), tau, np.pad(modal, (0, 0))))
    v1 = s.v.copy()
    mu2, _ = s.ApplyImpulse(g2)
    assert np.max(np.abs((s.v - v1) - dv)) <= 1e-10 * np.max(np.abs(dv))
    drive = f._drive_row
    assert mu2[drive] == pytest.approx(mu[drive], rel=1e-9)


def test_stepping_reproduces_solve_dynamic_bitwise(rotor10):
    """The same set-up and loop: one SolveDynamic, and DynamicSolver in pieces of 1 and 7 steps, variable basis."""
    def system():
        return rotor_cyclic_system(rotor10, damping_ratio=0.02)

    def settings():
        return fs.time_step_settings(1e-4, 0.03)

    def basis():
        return VariableBasis(10, threshold_rel=1e-3)

    mbs = system()
    ref = fs.SolveDynamic(mbs, settings(), basis())
    for piece in (1, 7):
        mbs2 = system()
        solver = DynamicSolver(mbs2, settings(), basis()).InitializeSolver()
        while solver.i < 300:
            solver.SolveSteps(min(piece, 300 - solver.i))
        res = solver.FinalizeSolver()
        assert np.array_equal(res.delta, ref.delta) and np.array_equal(res.active_modes, ref.active_modes)
        assert np.array_equal(mbs2.GetSensorStoredData(0), mbs.GetSensorStoredData(0))
    assert ref.active_modes.sum(axis=1).min() < 10          # the basis really changed the set


def test_one_step_path_reproduces_solve_dynamic_bitwise(rotor10):
    """A fixed basis stepped one step at a time takes the one-step path (the kernel's arguments kept between calls):
    the same records and sensors as one SolveDynamic, as the general path in pieces of 7."""
    def system():
        return rotor_cyclic_system(rotor10, damping_ratio=0.02)

    mbs = system()
    ref = fs.SolveDynamic(mbs, fs.time_step_settings(1e-4, 0.03))
    for piece in (1, 7):
        mbs2 = system()
        solver = DynamicSolver(mbs2, fs.time_step_settings(1e-4, 0.03)).InitializeSolver()
        while solver.i < 300:
            solver.SolveSteps(min(piece, 300 - solver.i))
        res = solver.FinalizeSolver()
        assert (solver._step_args is not None) == (piece == 1)          # the path under test ran,
        assert piece != 1 or solver._step_args[-1][2] is not None       # with the kernel's arguments held
        assert np.array_equal(res.delta, ref.delta) and np.array_equal(res.rec_lam, ref.rec_lam)
        assert np.array_equal(mbs2.GetSensorStoredData(0), mbs.GetSensorStoredData(0))
        assert res.info["newton_iterations"] == ref.info["newton_iterations"]


@pytest.mark.parametrize("damping", [0.0, 0.02])
def test_compiled_books_are_the_python_books(rotor4, damping):
    """FNCFStructure's compiled step and jump (load row, books, generalized impulse, KKT jump in one call each)
    against its Python path (the same kernels' pieces called one by one): the same state bitwise, the same books
    to round-off, over held forces, moments and impulses on a spinning, driven rotor."""
    runs = []
    for python in (False, True):
        rng = np.random.default_rng(3)
        f = FNCFStructure(rotor4, RotorDrive(t_start=0.0, t_full=0.002, profile="smooth"), 1e-4, damping, t_end=0.004)
        if python:
            f._kernel_arrays = lambda: None
        e0 = f.energy()
        for k in range(40):
            if k % 3 == 1:
                f.apply_impulse(1e-3 * rng.standard_normal(4), 1e-3 * rng.standard_normal())
            if k % 5 == 2:
                f.apply_force(rng.standard_normal(4), 0.1 * rng.standard_normal())
            f.advance()
        runs.append((f, e0))
    (a, ea), (b, eb) = runs
    assert np.array_equal(a.solver.q, b.solver.q) and np.array_equal(a.solver.v, b.solver.v)
    assert np.array_equal(a.solver.lam, b.solver.lam)
    for name in ("drive_work", "drive_impulse", "damping_dissipation", "impulse_work", "load_work"):
        x, y = getattr(a, name), getattr(b, name)
        assert x == pytest.approx(y, rel=1e-12, abs=1e-18), name
    assert np.allclose(a.received_impulse, b.received_impulse, rtol=1e-12, atol=1e-18)
    assert a.drive_work > 0 and a.impulse_work != 0 and a.load_work != 0          # every book was exercised
    # the books close on both paths (ρ∞ = 1: the remainder is the trapezoid's, small against the work done)
    assert abs(a.numerical_dissipation(ea)) < 1e-3 * (abs(a.drive_work) + abs(a.impulse_work) + abs(a.load_work))


def test_variable_basis_an_impulse_wakes_its_modes(rotor10):
    basis = VariableBasis(10, threshold_abs=1e-14)
    f = FNCFStructure(rotor10, SPIN, 1e-4, 0.02, low_mode_limit=np.inf, t_end=0.02, basis=basis)
    for _ in range(50):
        f.advance()
    assert f.active_modes.size < 10                           # quiet modes were dropped
    struck = np.setdiff1d(np.arange(10), f.active_modes)[0]
    modal = np.zeros(10)
    modal[struck] = 1e-3
    f.apply_impulse(modal, 0.0)
    assert struck in f.active_modes
    assert f.v[struck] == pytest.approx(1e-3, rel=1e-9)


def test_bad_input_is_rejected(rotor4):
    f = FNCFStructure(rotor4, SPIN, 1e-4, 0.0, t_end=2e-4)
    with pytest.raises(LoadError, match="modal load"):
        f.load.values(modal=np.ones(3))
    with pytest.raises(LoadError, match="impulse"):
        f.solver.ApplyImpulse(np.ones(3))
    with pytest.raises(LoadError, match="finite"):
        f.apply_impulse(np.array([0.0, np.nan, 0.0, 0.0]), 0.0)
    with pytest.raises(LoadError, match="modal values"):
        f.apply_impulse(np.zeros(3), 0.0)
    f.advance()
    f.advance()
    with pytest.raises(SettingsError, match="numberOfSteps"):
        f.advance()
    with pytest.raises(SettingsError, match="unresolved"):
        FNCFStructure(rotor4, SPIN, 1e-4, unresolved="ignored")
    with pytest.raises(SettingsError, match="InitializeSolver"):
        DynamicSolver(f.mbs).SolveSteps(1)
