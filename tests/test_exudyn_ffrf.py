"""Exudyn's ObjectFFRFreducedOrder reference (fncf_exu.bridges.exudyn) against independent references.

The model is a small free-free polyamide plate assembled here with scikit-fem, so these tests
do not depend on fncf_exu.fe's assembly.
"""
import numpy as np
import pytest
import scipy.sparse.linalg as spla
from scipy.integrate import solve_ivp


from fncf_exu.errors import SettingsError  # noqa: E402
from fncf_exu.bridges.exudyn import run_exudyn_ffrf  # noqa: E402
from fncf_exu.fem.modal import Material, ModalModel  # noqa: E402
from fncf_exu.rotor.loads import NodalLoad  # noqa: E402
from fncf_exu.rotor.drive import RotorDrive  # noqa: E402

L, H = 0.3, 0.02          # plate centred on the origin (= pin / frame origin)


def _plate_model(n_modes=6, nx=31, ny=4, material=Material()):
    from skfem import Basis, BilinearForm, ElementTriP1, ElementVector, MeshTri, asm
    from skfem.helpers import ddot, dot, sym_grad, trace

    mesh = MeshTri.init_tensor(np.linspace(-L / 2, L / 2, nx), np.linspace(-H / 2, H / 2, ny))
    basis = Basis(mesh, ElementVector(ElementTriP1()))
    E, nu, rho, t = material.E, material.nu, material.rho, material.thickness
    lam, mu = E * nu / (1 - nu ** 2), E / (2 * (1 + nu))     # plane-stress Lamé

    @BilinearForm
    def stiffness(u, v, w):
        eu, ev = sym_grad(u), sym_grad(v)
        return t * (2 * mu * ddot(eu, ev) + lam * trace(eu) * trace(ev))

    @BilinearForm
    def mass(u, v, w):
        return rho * t * dot(u, v)

    perm = basis.nodal_dofs.T.reshape(-1)                    # -> node-major xy
    K = asm(stiffness, basis)[perm][:, perm].tocsr()
    M = asm(mass, basis)[perm][:, perm].tocsr()
    X = mesh.p.T.copy()
    n = X.shape[0]
    lam_k, V = spla.eigsh(K, k=n_modes + 3, M=M, sigma=-1.0)
    R = np.zeros((2 * n, 3))
    R[0::2, 0] = 1.0
    R[1::2, 1] = 1.0
    R[0::2, 2], R[1::2, 2] = -X[:, 1], X[:, 0]
    R = R @ np.linalg.inv(np.linalg.cholesky(R.T @ (M @ R))).T
    order = np.argsort(lam_k)[3:]
    V, lam_k = V[:, order], lam_k[order]
    V = V - R @ (R.T @ (M @ V))                              # exact M-orthogonality to rigid modes
    # ARPACK's shift-invert vectors are accurate to its tolerance only (random start): a Ritz step on their
    # span makes ΦᵀKΦ diagonal to round-off, as ModalModel requires
    import scipy.linalg as sla
    lam_k, Y = sla.eigh(V.T @ (K @ V), V.T @ (M @ V))
    V = V @ Y
    V = V / np.sqrt(np.einsum("ij,ij->j", V, M @ V))
    return ModalModel(X, mesh.t.T.copy(), material, M, K, V, np.sqrt(lam_k), R)


@pytest.fixture(scope="module")
def plate():
    return _plate_model()


def _edge(model, x):
    return np.flatnonzero(np.isclose(model.nodes[:, 0], x))


def _tip_corner(model):
    return int(np.argmax(model.nodes[:, 0] + model.nodes[:, 1]))


def _nodal_vector(model, loads, t):
    f = np.zeros(2 * model.n_nodes)
    for load in loads:
        forces = load.nodal_forces(t)
        f[2 * load.nodes] += forces[:, 0]
        f[2 * load.nodes + 1] += forces[:, 1]
    return f


def test_quasi_static_three_point_bending(plate):
    """Slowly ramped, self-equilibrated three-point bending: ends pushed +y, middle -y (2F).

    With the frame pinned and not rotating, the modal equations decouple to
    q̈ + Ω² q = Φᵀf for ANY load (the pin reaction acts on frame coordinates only), so
    u = Φ Ω⁻² Φᵀ f is the model's exact quasi-static answer. The load is chosen with zero
    resultant force and moment so that this modal solution is also the physically meaningful
    one: no pin reaction and no inertia relief are involved, and it approximates the free-body
    FE static solution (rigid part removed). A cosine ramp over 20 first periods keeps the
    dynamic overshoot well below 0.1 %.
    """
    F, T1 = 10.0, 1.0 / plate.frequencies_hz[0]
    t_ramp = 20 * T1

    def ramp(t):
        return F * 0.5 * (1.0 - np.cos(np.pi * min(t, t_ramp) / t_ramp))

    def twice(t):
        return 2.0 * ramp(t)

    right, left = _edge(plate, L / 2), _edge(plate, -L / 2)
    middle = _edge(plate, 0.0)
    up, down = np.array([0.0, 1.0]), np.array([0.0, -1.0])
    loads = [NodalLoad(right, np.full(right.size, 1 / right.size), up, ramp),
             NodalLoad(left, np.full(left.size, 1 / left.size), up, ramp),
             NodalLoad(middle, np.full(middle.size, 1 / middle.size), down, twice)]
    f = _nodal_vector(plate, loads, 2 * t_ramp)
    assert abs(f[1::2].sum()) < 1e-12 and abs(plate.nodes[:, 0] @ f[1::2]) < 1e-12

    probe = _tip_corner(plate)
    dt = T1 / 40
    res = run_exudyn_ffrf(plate, RotorDrive(omega_max=0.0), loads, probe, dt, 25 * T1)

    u_ref = (plate.Phi @ ((plate.Phi.T @ f) / plate.omega ** 2))[[2 * probe, 2 * probe + 1]]
    held = res["t"] > t_ramp + T1
    u_exu = res["probe_deflection"][held].mean(axis=0)
    assert np.linalg.norm(u_exu - u_ref) < 0.01 * np.linalg.norm(u_ref)
    # the reference puts w_i·F on node i, so this also checks Exudyn's use of weightingFactors
    assert np.abs(res["probe_deflection"][held] - u_ref).max() < 0.01 * np.linalg.norm(u_ref)
    assert np.all(res["rotation_angle"] == 0.0)
    assert res["t"].shape == (res["steps"],) and res["probe_deflection"].shape == (res["steps"], 2)
    assert np.allclose(res["t"], dt * np.arange(1, res["steps"] + 1), rtol=0, atol=1e-15)


def test_prescribed_spin_follows_drive_and_rotating_frame_modal_ode(plate):
    """Spin-up 0 → 200 rad/s in 10 ms, no load.

    Checks (a) the reference node's angle is the prescribed θ(t) and the probe's global
    position is A(θ)(X + u); (b) the body-frame deflection follows the independent
    rotating-frame modal ODE, integrated by scipy to 1e-11:
        q̈ + 2ω G q̇ + (Ω² − ω² I + α G) q = ω² Φᵀ M X − α Φᵀ M J X,  G = Φᵀ M J Φ,
    (J = 90° rotation per node); (c) the settled radial stretch is the centrifugal value
    ρω²R³/(3E) of a spinning rod, i.e. O(ρω²r²/E) and small.
    """
    model = plate
    k, n = model.n_modes, model.n_nodes
    W, t_full, t_end, dt = 200.0, 0.01, 0.03, 1e-5
    drive = RotorDrive(omega_max=W, t_start=0.0, t_full=t_full)
    probe = _tip_corner(model)
    res = run_exudyn_ffrf(model, drive, [], probe, dt, t_end)
    t = res["t"]

    theta = np.array([drive.angle(ti) for ti in t])
    assert np.abs(res["rotation_angle"] - theta).max() < 1e-9
    p_body = model.nodes[probe] + res["probe_deflection"]
    c, s = np.cos(theta), np.sin(theta)
    p_glob = np.c_[c * p_body[:, 0] - s * p_body[:, 1], s * p_body[:, 0] + c * p_body[:, 1]]
    assert np.abs(p_glob - res["probe_position"]).max() < 1e-12
    assert abs(theta[-1]) > 1.0          # it really turned

    X = model.nodes.reshape(-1)
    JX = np.zeros(2 * n)
    JX[0::2], JX[1::2] = -model.nodes[:, 1], model.nodes[:, 0]
    JPhi = np.zeros_like(model.Phi)
    JPhi[0::2], JPhi[1::2] = -model.Phi[1::2], model.Phi[0::2]
    G = model.Phi.T @ (model.mass @ JPhi)
    cX, cJX = model.Phi.T @ (model.mass @ X), model.Phi.T @ (model.mass @ JX)
    O2 = np.diag(model.omega ** 2)

    def rhs(ti, y):
        q, v = y[:k], y[k:]
        w, a = drive.angular_velocity(ti), drive.angular_acceleration(ti)
        acc = w * w * cX - a * cJX - 2 * w * G @ v - (O2 - w * w * np.eye(k) + a * G) @ q
        return np.concatenate([v, acc])

    opts = dict(method="DOP853", rtol=1e-11, atol=1e-16, dense_output=True)
    s1 = solve_ivp(rhs, (0.0, t_full), np.zeros(2 * k), **opts)   # split at the ω kink
    s2 = solve_ivp(rhs, (t_full, t_end), s1.y[:, -1], **opts)
    q = np.where(t <= t_full, s1.sol(np.minimum(t, t_full))[:k], s2.sol(np.maximum(t, t_full))[:k])
    u_ref = (model.Phi[[2 * probe, 2 * probe + 1]] @ q).T
    scale = np.abs(u_ref).max(axis=0)
    assert np.all(np.abs(res["probe_deflection"] - u_ref).max(axis=0) < 0.03 * scale)

    rod = model.material.rho * W ** 2 * (L / 2) ** 3 / (3 * model.material.E)
    settled = res["probe_deflection"][t > t_full + 0.005, 0].mean()
    assert settled == pytest.approx(rod, rel=0.05)
    assert np.abs(res["probe_deflection"]).max() < 3 * rod


def test_free_vibration_frequency_of_first_mode(plate):
    """Initial deflection in flexible mode 0, no drive, no load: the probe oscillates as
    φ_0 a cos(ω_0 t) (the pinned, non-rotating frame does not couple the modes)."""
    model = plate
    probe = _tip_corner(model)
    f0 = model.frequencies_hz[0]
    a = 1e-4
    q0 = np.zeros(model.n_modes)
    q0[0] = a
    dt, t_end = 1.0 / (100 * f0), 10.0 / f0
    res = run_exudyn_ffrf(model, RotorDrive(omega_max=0.0), [], probe, dt, t_end,
                          initial_modal_coordinates=q0)
    y = res["probe_deflection"][:, 1]
    t = res["t"]
    i = np.flatnonzero(np.sign(y[:-1]) != np.sign(y[1:]))
    tz = t[i] - y[i] * (t[i + 1] - t[i]) / (y[i + 1] - y[i])     # linear zero crossings
    f_measured = (tz.size - 1) / (2.0 * (tz[-1] - tz[0]))
    assert f_measured == pytest.approx(f0, rel=0.01)
    amplitude = abs(model.Phi[2 * probe + 1, 0]) * a
    assert np.abs(y).max() == pytest.approx(amplitude, rel=0.02)


def test_rejects_bad_settings(plate):
    with pytest.raises(SettingsError):
        run_exudyn_ffrf(plate, RotorDrive(), [], 0, dt=0.0, t_end=1.0)
    with pytest.raises(SettingsError):
        run_exudyn_ffrf(plate, RotorDrive(), [], 0, dt=1e-3, t_end=1e-2,
                        initial_modal_coordinates=np.zeros(plate.n_modes + 1))
