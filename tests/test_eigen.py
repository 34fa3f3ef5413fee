"""ComputeODE2Eigenvalues and SolveStaticLinear on systems with closed forms: masses on springs, a hanging
rigid compound pendulum (the equilibrium multipliers matter), a free-floating flexible FNCF beam."""
import numpy as np
import pytest

from fncf_exu import system as fs
from fncf_exu.errors import SettingsError
from fncf_exu.items.cartesian_spring_damper import CartesianSpringDamper
from fncf_exu.items.joint_revolute_2d import RevoluteJoint2D
from fncf_exu.items.load_mass_proportional import LoadMassProportional
from fncf_exu.items.markers import MarkerBodyPosition
from fncf_exu.multibody_scenarios import PendulumFlexible


def spring_chain(m=2.0, k=(800.0, 200.0), gravity=0.0):
    mbs = fs.MainSystem()
    g = mbs.AddObject(fs.ObjectGround())
    p = mbs.AddObject(fs.ObjectMassPoint2D(physicsMass=m))
    mbs.AddObject(CartesianSpringDamper((mbs.AddMarker(MarkerBodyPosition(g)), mbs.AddMarker(MarkerBodyPosition(p))),
                                        stiffness=k, damping=(3.0, 3.0)))
    if gravity:
        mbs.AddLoad(LoadMassProportional(p, (0.0, -gravity)))
    return mbs


def test_mass_on_a_cartesian_spring_damper():
    m, k = 2.0, (800.0, 200.0)
    mbs = spring_chain(m, k, gravity=9.81)
    f, V = fs.ComputeODE2Eigenvalues(mbs, convert2Frequencies=True)
    exact = np.sqrt(np.sort(k) / m) / (2 * np.pi)
    assert np.allclose(f, exact, rtol=1e-13, atol=0)
    M = mbs.problem(None).mass
    assert np.allclose(V.T @ M @ V, np.eye(2), atol=1e-13)           # mass-normalised
    assert abs(V[0, 0]) < 1e-13 and abs(V[1, 1]) < 1e-13               # soft y first, then x
    w2, _ = fs.ComputeODE2Eigenvalues(mbs, numberOfEigenvalues=1)
    assert w2[0] == pytest.approx(min(k) / m, rel=1e-13)
    static = fs.SolveStaticLinear(mbs)
    assert static.q == pytest.approx([0.0, -m * 9.81 / k[1]], abs=1e-15)
    assert static.info["static_residual"] <= 1e-13


def test_two_masses_in_series():
    """ground –k– m –k– m along x: ω² = (3 ∓ √5)/2 · k/m."""
    m, k = 0.5, 1e3
    mbs = fs.MainSystem()
    g = mbs.AddObject(fs.ObjectGround())
    a = mbs.AddObject(fs.ObjectMassPoint2D(physicsMass=m, referencePosition=(1.0, 0.0)))
    b = mbs.AddObject(fs.ObjectMassPoint2D(physicsMass=m, referencePosition=(2.0, 0.0)))
    mg, ma, mb = (mbs.AddMarker(MarkerBodyPosition(i)) for i in (g, a, b))
    mbs.AddObject(CartesianSpringDamper((mg, ma), stiffness=(k, 0.0), offset=(1.0, 0.0)))
    mbs.AddObject(CartesianSpringDamper((ma, mb), stiffness=(k, 0.0), offset=(1.0, 0.0)))
    w2, V = fs.ComputeODE2Eigenvalues(mbs)
    exact = np.array([0.0, 0.0, (3 - np.sqrt(5)) / 2 * k / m, (3 + np.sqrt(5)) / 2 * k / m])  # y is free
    assert np.allclose(w2, exact, rtol=1e-12, atol=1e-12 * exact.max())
    with pytest.raises(SettingsError, match="singular"):
        fs.SolveStaticLinear(mbs)                       # free in y: no static equilibrium


def hanging_pendulum(m, length, c, J):
    mbs = fs.MainSystem()
    g = mbs.AddObject(fs.ObjectGround())
    bar = mbs.AddObject(fs.ObjectRigidBody2D(physicsMass=m, physicsInertia=J, referenceRotation=-0.5 * np.pi,
                                             physicsCenterOfMass=(c, 0.0)))
    mbs.AddObject(RevoluteJoint2D((mbs.AddMarker(MarkerBodyPosition(g)), mbs.AddMarker(MarkerBodyPosition(bar)))))
    mbs.AddLoad(LoadMassProportional(bar, (0.0, -9.81)))
    return mbs


def test_rigid_compound_pendulum_small_amplitude_frequency():
    """f = sqrt(m g c / I_pivot) / 2π about the hanging state, which needs the equilibrium multipliers:
    the joint's λ carries the weight and its H(λ) term is the whole restoring stiffness."""
    m, length = 1.5, 0.4
    c, J = 0.5 * length, m * length ** 2 / 12
    mbs = hanging_pendulum(m, length, c, J)
    f, V, info = fs.ComputeODE2Eigenvalues(mbs, convert2Frequencies=True, returnInfo=True)
    exact = np.sqrt(m * 9.81 * c / (J + m * c * c)) / (2 * np.pi)
    assert f.shape == (1,) and f[0] == pytest.approx(exact, rel=1e-12)
    assert info["static_imbalance_relative"] <= 1e-14 and info["degrees_of_freedom"] == 1
    # the joint reaction carries the weight: λ of the hanging state from the static solve gives the same
    static = fs.SolveStaticLinear(mbs)
    assert np.max(np.abs(static.displacement)) <= 1e-15
    f2, _ = fs.ComputeODE2Eigenvalues(mbs, convert2Frequencies=True, multipliers=static.lam)
    assert f2[0] == pytest.approx(exact, rel=1e-12)
    # without them, the linearisation has no restoring stiffness at all
    f0, _ = fs.ComputeODE2Eigenvalues(mbs, convert2Frequencies=True, multipliers=np.zeros(static.lam.size))
    assert f0[0] <= 1e-6 * exact
    # about a horizontal pose the pendulum is not in equilibrium: reported, not hidden
    q = mbs.problem(None).initial_coordinates()[0]
    q[2:4] = [1.0, 0.0]
    _, _, info = fs.ComputeODE2Eigenvalues(mbs, coordinates=q, returnInfo=True)
    assert info["static_imbalance_relative"] > 0.1


def test_free_floating_flexible_beam_has_its_free_free_frequencies():
    """A free FNCF beam linearised at rest: three zero (rigid) eigenvalues and ω_k of its free-free modes,
    to round-off (the modes are mass-orthogonal to the rigid motions about the frame origin)."""
    model = PendulumFlexible().beam.model()
    for form in ("compact", "planar"):
        mbs = fs.MainSystem()
        mbs.AddObject(fs.ObjectFNCF(model, form))
        w2, V, info = fs.ComputeODE2Eigenvalues(mbs, returnInfo=True)
        assert info["degrees_of_freedom"] == 3 + model.n_modes
        scale = model.omega.max() ** 2
        assert np.all(np.abs(w2[:3]) <= 1e-10 * scale)
        assert np.max(np.abs(w2[3:] - model.omega ** 2)) <= 1e-12 * scale, form


def test_bad_input_is_named():
    mbs = spring_chain()
    with pytest.raises(SettingsError, match="coordinates must be 2 finite values"):
        fs.ComputeODE2Eigenvalues(mbs, coordinates=[0.0])
    with pytest.raises(SettingsError, match="numberOfEigenvalues must lie in \\[0, 2\\]"):
        fs.ComputeODE2Eigenvalues(mbs, numberOfEigenvalues=5)
    with pytest.raises(SettingsError, match="refinementIterations"):
        fs.SolveStaticLinear(mbs, refinementIterations=-1)
