"""Spectral radius of the free-spin step map (tools/corotational_spin.py prototype against the landed scheme), 1 mode,
compact: complex-step Jacobian about the spin after 20 steps, rotated back into the moving frame; the neutral
(phase, rate) pair at z = 1 of a free rotation is set aside.   python tools/corotational_spin_map.py"""
import runpy, numpy as np, fncf_exu as fx
import fncf_exu.system as fs
from fncf_exu.solvers.generalized_alpha import GeneralizedAlpha, GeneralizedAlphaSettings, NewtonSettings, State
from pathlib import Path
ROOT = Path(__file__).resolve().parents[1]
m = runpy.run_path(str(ROOT / "tools" / "corotational_spin.py")); fsp = runpy.run_path(str(ROOT / "tools" / "free_spin.py"))
RPM = 2 * np.pi / 60
model = fx.rotor_modal_model(10).truncated(1)
def radius(rpm, rho, dt, cor):
    w0 = rpm * RPM
    mbs = fs.MainSystem()
    body = mbs.AddObject(fs.ObjectFNCF(model, "compact", initialAngularVelocity=[0, 0, w0],
                                       initialModalCoordinates=fsp["steady_deflection"](model, w0)))
    mbs.AddConstraint(fs.PinnedReference(body)); mbs.Assemble()
    pr = mbs.problem(None)
    sol = GeneralizedAlpha(GeneralizedAlphaSettings(spectralRadius=rho), NewtonSettings(relativeTolerance=1e-13, useModifiedNewton=False), engine="numpy")
    q0, v0 = pr.initial_coordinates(0.0)
    st = sol.initial_state(pr, 0.0, q0, v0)
    for k in range(1, 21):      # settle the start-up transient
        st = m["corotational_step"](sol, pr, st, dt, k * dt, m["frame_rate"](pr, st.q, st.v) if cor else 0.0)
    nq = pr.nq
    x0 = np.concatenate([st.q, st.v, st.a, st.acc])
    J = np.empty((4 * nq, 4 * nq))
    base = None
    for j in range(4 * nq):
        x = x0.astype(complex); x[j] += 1e-30j
        s = State(st.t, x[:nq], x[nq:2*nq], x[2*nq:3*nq], x[3*nq:], st.lam.astype(complex))
        W = m["frame_rate"](pr, s.q, s.v) if cor else 0.0
        s1 = m["corotational_step"](sol, pr, s, dt, st.t + dt, W)
        J[:, j] = np.concatenate([s1.q, s1.v, s1.a, s1.acc]).imag / 1e-30
        base = s1
    phi = -(np.arctan2(base.q[pr._rot[1]].real, base.q[pr._rot[0]].real) - np.arctan2(st.q[pr._rot[1]], st.q[pr._rot[0]]))
    sel = pr._px < nq; px, py = pr._px[sel], pr._py[sel]
    c, s_ = np.cos(phi), np.sin(phi)
    for b in range(4):
        ix, iy = px + b * nq, py + b * nq
        J[ix], J[iy] = c * J[ix] - s_ * J[iy], s_ * J[ix] + c * J[iy]
    w = np.linalg.eigvals(J)
    near = np.argsort(np.abs(w - 1))[:2]
    rest = np.delete(w, near)
    return [np.max(np.abs(rest)), np.abs(w[near]).max()]
if __name__ == "__main__":
  for dt in (1e-4, 1e-3):
    for rpm in (1000, 5000, 15000):
        for rho in (0.5, 0.9, 1.0):
            print(f"dt {dt:g} {rpm} rpm ρ∞ {rho}: radius − 1 without the pair at 1: landed {radius(rpm, rho, dt, False)[0]-1:+.2e}, co-rotational {radius(rpm, rho, dt, True)[0]-1:+.2e}", flush=True)
