"""A linear modal body in a prescribed rotating frame, stepped by the exact damped-oscillator propagator, for
two-way DEM coupling (SPEC §13): cheap enough to advance at every DEM step, with impulses applied as jumps.

World position of a material point: R(θ)(X + Φ q), θ(t) prescribed, the frame origin pinned. With
u = X + Φq and S the 90° rotation per node, the kinetic energy is T = ½ vᵀMv, v = θ̇ S u + Φ q̇, and Lagrange's
equations for q give (Φ mass-normalised, D = diag(2ζω))

    q̈ + D q̇ + Ω² q = Φᵀ f_body + θ̇²(e + P q) − θ̈ (s + Hᵀ q) − θ̇ (Hᵀ − H) q̇,

e = ΦᵀSᵀMSX, P = ΦᵀSᵀMSΦ, s = ΦᵀMSX, H = ΦᵀSᵀMΦ. The spin terms are small here (θ̇ ≤ 11 rad/s against
ω₁ ≈ 1900 rad/s) and are held at their start-of-step value. The angular momentum about the pin,
L = ∂T/∂θ̇ = θ̇(J₀ + 2eᵀq + qᵀPq) + (sᵀ + qᵀH) q̇, gives the drive torque τ = dL/dt − (contact moment), and the
drive work Σ θ̇ ΔL_drive, independent of the energy books.
"""
import numpy as np
import scipy.sparse as sp

from fncf_exu.coupling.modal_boundary import ModalBoundary
from fncf_exu.errors import SettingsError


def _rotate90(n_nodes):
    """S: per node (x, y) → (−y, x), as a sparse (2n, 2n) matrix."""
    rows = np.arange(2 * n_nodes)
    cols = rows ^ 1                                  # x ↔ y of the same node
    vals = np.where(rows % 2 == 0, -1.0, 1.0)
    return sp.csr_matrix((vals, (rows, cols)), shape=(2 * n_nodes, 2 * n_nodes))


class ModalStructure(ModalBoundary):
    """The pinned, driven modal body of ``model`` (a :class:`~fncf_exu.fem.modal.ModalModel`, 2D).

    ``drive`` has ``angle``, ``angular_velocity`` and ``angular_acceleration`` of t; ``damping_ratio`` is the
    modal ζ (< 1). Modes with ω_k·dt ≤ ``low_mode_limit`` are the "low" modes: they take contact impulses as a
    jump of their velocity (their mobility is what a DEM proxy body must reproduce, SPEC §13); the others
    would ring many times per step: they take the same impulse as a force held over the next step and follow
    their loads quasi-statically (q_k = f_k/ω_k², no velocity, no damping).
    """

    def __init__(self, model, drive, dt, damping_ratio=0.0, low_mode_limit=1.0):
        if not (np.isfinite(dt) and dt > 0):
            raise SettingsError(f"dt must be finite and > 0, got {dt!r}")
        if not (np.isfinite(damping_ratio) and 0 <= damping_ratio < 1):
            raise SettingsError(f"damping_ratio must lie in [0, 1), got {damping_ratio!r}")
        if model.dim != 2:
            raise SettingsError(f"ModalStructure is planar; the model has dim {model.dim!r}")
        self.model, self.drive, self.dt = model, drive, float(dt)
        self.Phi = np.asarray(model.Phi, dtype=float)
        self.m = self.Phi.shape[1]
        self.omega = np.asarray(model.omega, dtype=float)
        self.zeta = float(damping_ratio)
        self.damping = 2.0 * self.zeta * self.omega
        self.low = self.omega * self.dt <= low_mode_limit
        self.modes3 = self.Phi.T.reshape(self.m, model.n_nodes, 2)           # (m, n, 2)
        M = sp.csr_matrix(model.mass)
        S = _rotate90(model.n_nodes)
        X = np.asarray(model.nodes, dtype=float).ravel()
        SX, SPhi = S @ X, S @ self.Phi
        MSX, MSPhi = M @ SX, M @ SPhi
        self.J0 = float(SX @ MSX)
        self.e = SPhi.T @ MSX
        self.P = SPhi.T @ MSPhi
        self.s = self.Phi.T @ MSX
        self.H = SPhi.T @ (M @ self.Phi)
        self._gyro = self.H.T - self.H
        self._propagator()
        self.t = 0.0
        self.q = np.zeros(self.m)
        self.v = np.zeros(self.m)
        self.held = np.zeros(self.m)       # modal contact force held over the next step
        self.damping_dissipation = 0.0     # ∫ q̇ᵀDq̇ dt, exact for the propagator
        self.drive_work = 0.0
        self.drive_impulse = 0.0           # ∫ τ dt

    def _propagator(self):
        w, z, h = self.omega, self.zeta, self.dt
        wd = w * np.sqrt(1.0 - z * z)
        decay = np.exp(-z * w * h)
        c, s = np.cos(wd * h), np.sin(wd * h)
        self._c, self._sn, self._decay, self._wd, self._w2 = c, s / wd, decay, wd, w * w

    # ------------------------------------------------------------------ state

    def theta(self, t=None):
        return float(self.drive.angle(self.t if t is None else t))

    def theta_dot(self, t=None):
        return float(self.drive.angular_velocity(self.t if t is None else t))

    def angular_momentum(self, q=None, v=None, t=None):
        q = self.q if q is None else q
        v = self.v if v is None else v
        w = self.theta_dot(t)
        return float(w * (self.J0 + 2.0 * self.e @ q + q @ self.P @ q) + (self.s + q @ self.H) @ v)

    def kinetic_energy(self, q=None, v=None, t=None):
        q = self.q if q is None else q
        v = self.v if v is None else v
        w = self.theta_dot(t)
        return float(0.5 * w * w * (self.J0 + 2.0 * self.e @ q + q @ self.P @ q) + w * (self.s + q @ self.H) @ v
                     + 0.5 * v @ v)

    def strain_energy(self, q=None):
        q = self.q if q is None else q
        return float(0.5 * np.sum(self._w2 * q * q))

    def energy(self):
        return self.kinetic_energy() + self.strain_energy()

    # ------------------------------------------------------------------ stepping

    def advance(self, extra_force=None):
        """Advance [t, t + dt] with the held contact force, the spin terms (start-of-step values) and
        ``extra_force`` (modal, constant over the step). Books the damping dissipation and the drive work."""
        t0, h = self.t, self.dt
        w0, a0 = self.theta_dot(t0), float(self.drive.angular_acceleration(t0))
        q0, v0 = self.q, self.v
        f = self.held.copy()
        if extra_force is not None:
            f += extra_force
        if w0 or a0:
            f += w0 * w0 * (self.e + self.P @ q0) - a0 * (self.s + self.H.T @ q0) - w0 * (self._gyro @ v0)
        L0 = self.angular_momentum(q0, v0, t0)
        y0 = q0 - f / self._w2
        E, c, sn = self._decay, self._c, self._sn
        zw = self.zeta * self.omega
        q1 = f / self._w2 + E * (c * y0 + sn * (v0 + zw * y0))
        v1 = E * (c * v0 - sn * (self._w2 * y0 + zw * v0))
        # exact per mode: the work of the constant force minus the change of the mode's energy
        e0 = 0.5 * (v0 * v0 + self._w2 * q0 * q0)
        e1 = 0.5 * (v1 * v1 + self._w2 * q1 * q1)
        low = self.low
        self.damping_dissipation += float(np.sum((f * (q1 - q0) - (e1 - e0))[low]))
        # unresolved modes follow their load quasi-statically (a held force would leave them ringing with
        # energy that no sphere paid for, SPEC §13)
        q1 = np.where(low, q1, f / self._w2)
        v1 = np.where(low, v1, 0.0)
        self.q, self.v, self.t = q1, v1, t0 + h
        self.held = np.zeros(self.m)
        w1 = self.theta_dot()
        dL = self.angular_momentum() - L0
        self.drive_work += 0.5 * (w0 + w1) * dL       # exact for the rigid part, ½J₀Δ(θ̇²)
        self.drive_impulse += dL

    def apply_impulse(self, modal, moment):
        """A contact impulse at the current time: its modal part ``modal`` (Φᵀ j) jumps the low modes' velocities
        and is held as a force over the next step on the others; ``moment`` is its angular impulse about the
        pin (world), which the drive reacts."""
        w = self.theta_dot()
        L0 = self.angular_momentum()
        self.v = self.v + np.where(self.low, modal, 0.0)
        self.held = self.held + np.where(self.low, 0.0, modal / self.dt)
        drive = self.angular_momentum() - L0 - moment
        self.drive_work += w * drive
        self.drive_impulse += drive

    def apply_force(self, modal, moment):
        """A force over the coming step (modal Φᵀ f and its world moment about the pin), on all modes (one-way
        replay: the force of the step it came from)."""
        self.held = self.held + modal
        w = self.theta_dot()
        # the drive reacts the moment; θ̇ varies little within a step
        self.drive_work -= w * moment * self.dt
        self.drive_impulse -= moment * self.dt
