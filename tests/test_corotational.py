"""generalizedAlpha.corotationalFrame (SPEC §10 free spin) in the solver: the Newmark/α relations of each step act in
a frame turning at a free body's own spin. A free FNCF rotor then keeps ω at ρ∞ < 1 where the landed scheme loses
it, the compiled kernel and the numpy reference step agree, second order is kept, and a driven rotor is bitwise
unchanged by this setting (its frame is not free). generalizedAlpha.corotationalDrive (a driven frame, W = θ̇): the
engines agree, W = 0 at rest is the landed step bit for bit, second order is kept."""
import runpy
from pathlib import Path

import numpy as np
import pytest

import fncf_exu.system as fs
from fncf_exu.items.sensors import SensorBody
from fncf_exu.rotor.cases import rotor_cyclic_system

ROOT = Path(__file__).resolve().parents[1]
RPM = 2 * np.pi / 60


@pytest.fixture(scope="module")
def free_spin_tool():
    return runpy.run_path(str(ROOT / "tools" / "free_spin.py"))


def _free(model, tool, rpm, rho, dt, t_end, corot, engine="numba", form="compact", modal_velocities=None):
    """(1 − ω(t_end)/ω(0), final [recorded q, δ], max constraint residual, recorded q's full positions) of the free
    pinned rotor from its steady deflection."""
    w0 = rpm * RPM
    mbs = fs.MainSystem()
    body = mbs.AddObject(fs.ObjectFNCF(model, form, initialAngularVelocity=[0.0, 0.0, w0],
                                       initialModalCoordinates=tool["steady_deflection"](model, w0),
                                       initialModalVelocities=modal_velocities))
    mbs.AddConstraint(fs.PinnedReference(body))
    spin = mbs.AddSensor(SensorBody(body, "AngularVelocity"))
    mbs.Assemble()
    s = fs.time_step_settings(dt, t_end)
    s.engine = engine
    s.timeIntegration.generalizedAlpha.spectralRadius = rho
    s.timeIntegration.generalizedAlpha.corotationalFrame = corot
    s.timeIntegration.newton.relativeTolerance = 1e-12
    r = fs.SolveDynamic(mbs, s)
    return (1 - r.sensor_values()[mbs.sensors[spin]][-1, -1] / w0, np.concatenate([r.rec_q[-1], r.delta[-1]]),
            float(np.max(r.constraint_residual)), r.q_index)


@pytest.mark.parametrize("engine", ["numba", "numpy"])
def test_free_spin_keeps_omega(free_spin_tool, rotor10, engine):
    """1000 rpm, ρ∞ 0.5, dt 1e-4, 10 modes, 0.01 s from the steady deflection (ω constant in the exact solution)."""
    landed = _free(rotor10, free_spin_tool, 1000, 0.5, 1e-4, 0.01, False, engine)[0]
    loss, _, residual, _ = _free(rotor10, free_spin_tool, 1000, 0.5, 1e-4, 0.01, True, engine)
    print(f"\n{engine}: loss of ω landed {landed:.3e}, co-rotational {loss:.3e}, |c| {residual:.1e}")
    assert landed > 1e-6                 # the defect is there (6.1e-6, mostly the start-up transient)
    assert abs(loss) <= 1e-11
    assert residual <= 1e-10


def test_kernel_agrees_with_numpy_reference_and_prototype(free_spin_tool, rotor10):
    """A vibrating free rotor (ω varies), 3000 rpm, ρ∞ 0.9: the compiled loop, the numpy step and the prototype
    (tools/corotational_spin.py, exact Newton) end at the same state."""
    model = rotor10.truncated(3)
    dv = 0.05 * np.ones(model.n_modes)
    _, q_k, _, idx = _free(model, free_spin_tool, 3000, 0.9, 1e-4, 0.005, True, "numba", modal_velocities=dv)
    _, q_n, _, _ = _free(model, free_spin_tool, 3000, 0.9, 1e-4, 0.005, True, "numpy", modal_velocities=dv)
    _, q_l, _, _ = _free(model, free_spin_tool, 3000, 0.9, 1e-4, 0.005, False, "numba", modal_velocities=dv)
    proto = runpy.run_path(str(ROOT / "tools" / "corotational_spin.py"))
    st = proto["free_spin"](model, 3000, 0.9, 1e-4, 0.005, "compact", True, modal_velocities=dv)[1]
    q_p = np.asarray(st.q)[idx]
    scale = np.max(np.abs(q_k))
    gap_numpy = np.max(np.abs(q_k - q_n)) / scale
    gap_landed = np.max(np.abs(q_k - q_l)) / scale
    gap_proto = np.max(np.abs(q_k[:idx.size] - q_p)) / np.max(np.abs(q_p))
    print(f"\nkernel vs numpy {gap_numpy:.2e}, vs prototype {gap_proto:.2e}, vs landed {gap_landed:.2e}")
    assert gap_numpy <= 1e-9
    assert gap_proto <= 1e-9
    assert gap_landed > 1e3 * max(gap_numpy, gap_proto)       # the comparison can tell the schemes apart


def test_corotational_kernel_is_second_order(free_spin_tool, rotor10):
    """A free rotor that spins at 3000 rpm and vibrates, compiled loop: errors in q(t_end) against the same
    scheme at h/16 fall at order 2 ± 0.3; that reference agrees with the landed scheme's own fine run to the
    latter's error, so it converges to the same solution."""
    model = rotor10.truncated(1)
    dv = 0.05 * np.ones(1)
    hs, h_ref, t_end = (2e-4, 1e-4, 5e-5), 1.25e-5, 0.01
    run = lambda h, c: _free(model, free_spin_tool, 3000, 0.9, h, t_end, c, modal_velocities=dv)[1]  # noqa: E731
    out = {}
    for cor in (False, True):
        ref = run(h_ref, cor)
        errs = np.array([np.max(np.abs(run(h, cor) - ref)) for h in hs]) / np.max(np.abs(ref))
        out[cor] = errs, ref
        orders = np.log2(errs[:-1] / errs[1:])
        print(f"\n{'co-rotational' if cor else 'landed'}: errors {errs}, orders {orders}")
        assert np.all(np.abs(orders - 2) <= 0.3), orders
    ref_gap = np.max(np.abs(out[True][1] - out[False][1])) / np.max(np.abs(out[False][1]))
    assert ref_gap <= 2 * out[False][0][-1] / 16, ref_gap
    assert out[True][0][-1] < 0.1 * out[False][0][-1]     # the frame's numerical damping was the dominant error


def test_driven_rotor_is_bitwise_unchanged(rotor10):
    """rotor-cyclic (PrescribedRotation: the frame is not free) with corotationalFrame on is the same run as with it
    off, bit for bit (the driven frame has its own setting, corotationalDrive)."""
    runs = []
    for cor in (False, True):
        mbs = rotor_cyclic_system(rotor10)
        s = fs.time_step_settings(1e-4, 0.02)
        s.timeIntegration.generalizedAlpha.corotationalFrame = cor
        runs.append(fs.SolveDynamic(mbs, s).arrays()["sensor_values"])
    assert np.array_equal(runs[0], runs[1])
    assert np.max(np.abs(runs[0])) > 0.0


def test_variable_basis_in_kernel_matches_python_set_changes(free_spin_tool, rotor10, monkeypatch):
    """A vibrating free rotor under the predictive VariableBasis (its set changes between 4 and 10 modes): the set
    changes inside the compiled loop (kernels.integrate_variable) and back in Python give the same run with the
    co-rotational frame, which differs from the landed one."""
    import fncf_exu.system.main_system as ms
    from fncf_exu.solvers.basis import DEFAULT_THRESHOLD_REL, VariableBasis
    w0 = 1000 * RPM

    def run(corot, in_kernel):
        monkeypatch.setattr(ms, "IN_KERNEL_SELECTION", in_kernel)
        mbs = fs.MainSystem()
        body = mbs.AddObject(fs.ObjectFNCF(rotor10, "compact", initialAngularVelocity=[0.0, 0.0, w0],
                                           initialModalCoordinates=free_spin_tool["steady_deflection"](rotor10, w0),
                                           initialModalVelocities=0.02 * np.ones(rotor10.n_modes)))
        mbs.AddConstraint(fs.PinnedReference(body))
        mbs.Assemble()
        s = fs.time_step_settings(1e-4, 0.05)
        s.timeIntegration.generalizedAlpha.spectralRadius = 0.5
        s.timeIntegration.generalizedAlpha.corotationalFrame = corot
        r = fs.SolveDynamic(mbs, s, basis=VariableBasis(rotor10.n_modes, threshold_rel=DEFAULT_THRESHOLD_REL))
        return r.delta.copy(), r.active_modes.sum(axis=1)

    d_k, n_k = run(True, True)
    d_p, n_p = run(True, False)
    d_l, _ = run(False, True)
    scale = np.max(np.abs(d_k))
    assert n_k.min() < n_k.max()                     # the set does change
    assert np.array_equal(n_k, n_p)
    gap = np.max(np.abs(d_k - d_p)) / scale
    print(f"\nin-kernel vs Python set changes {gap:.2e}, vs landed {np.max(np.abs(d_k - d_l)) / scale:.2e}")
    assert gap <= 1e-10
    assert np.max(np.abs(d_k - d_l)) / scale > 1e3 * gap


# ---- a driven frame: generalizedAlpha.corotationalDrive (W = the drive's θ̇) ---------------------------------------

def _driven(model, drive, dt, t_end, corot, engine="numba", loads=None):
    """(sensor values, final [recorded q, δ]) of the pinned rotor under ``drive``."""
    mbs = rotor_cyclic_system(model, drive=drive, loads=loads)
    s = fs.time_step_settings(dt, t_end)
    s.engine = engine
    s.timeIntegration.generalizedAlpha.corotationalDrive = corot
    s.timeIntegration.generalizedAlpha.corotationalDriveThreshold = 0.0     # corot: at every spin, 100 rpm too
    s.timeIntegration.newton.relativeTolerance = 1e-12
    r = fs.SolveDynamic(mbs, s)
    return r.arrays()["sensor_values"][:, 0, :], np.concatenate([r.rec_q[-1], r.delta[-1]])


def test_driven_kernel_agrees_with_numpy_and_is_landed_at_rest(rotor10):
    """rotor-cyclic (3 modes) through the drive's ramp start at 0.2 s: the compiled loop and the numpy step agree,
    the steps before the ramp (θ̇ = 0, so W = 0) are the landed ones bit for bit, and the spinning part differs from
    the landed scheme by far more than the engines do."""
    from fncf_exu.rotor.drive import RotorDrive
    model = rotor10.truncated(3)
    drive = RotorDrive(t_start=0.2, t_full=0.25)
    k, _ = _driven(model, drive, 1e-4, 0.26, True)
    n, _ = _driven(model, drive, 1e-4, 0.26, True, engine="numpy")
    landed, _ = _driven(model, drive, 1e-4, 0.26, False)
    rest = 2000                                  # steps ending at t ≤ 0.2
    scale = np.max(np.abs(k))
    gap = np.max(np.abs(k - n)) / scale
    gap_landed = np.max(np.abs(k[rest:] - landed[rest:])) / scale
    print(f"\ndriven: kernel vs numpy {gap:.2e}, vs landed {gap_landed:.2e}")
    assert np.array_equal(k[:rest], landed[:rest])
    assert gap <= 1e-9
    assert gap_landed > 1e3 * gap


def test_driven_corotational_is_second_order(rotor10):
    """A C² spin-up to 3000 rpm in 10 ms (1 mode, no load: the ramp excites the mode), compiled loop: errors in
    q(t_end) against the same scheme at h/16 fall at order 2 ± 0.3, and that reference agrees with the landed
    scheme's own fine run to the latter's error (the same limit)."""
    from fncf_exu.rotor.drive import SmoothRotorDrive
    model = rotor10.truncated(1)
    drive = SmoothRotorDrive(omega_max=3000 * RPM, t_start=0.0, t_full=0.01)
    hs, h_ref, t_end = (2e-4, 1e-4, 5e-5), 1.25e-5, 0.02
    out = {}
    for cor in (False, True):
        ref = _driven(model, drive, h_ref, t_end, cor, loads=[])[1]
        errs = np.array([np.max(np.abs(_driven(model, drive, h, t_end, cor, loads=[])[1] - ref)) for h in hs])
        errs /= np.max(np.abs(ref))
        orders = np.log2(errs[:-1] / errs[1:])
        out[cor] = errs, ref
        print(f"\n{'co-rotational drive' if cor else 'landed'}: errors {errs}, orders {orders}")
        assert np.all(np.abs(orders - 2) <= 0.3), orders
    ref_gap = np.max(np.abs(out[True][1] - out[False][1])) / np.max(np.abs(out[False][1]))
    print(f"fine references differ by {ref_gap:.2e}")
    assert ref_gap <= 2 * out[False][0][-1] / 16, ref_gap
