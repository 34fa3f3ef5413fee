"""The FNCF flexible body in its three forms (SPEC §2–3).

Coordinates q = [t (d), ρ (r), δ (m), γ (m·r)], with γ_k = δ_k ρ enforced by bilinear constraints:

========  ===  ===  =====================  ============  ==============
form       d    r   ρ                      coordinates   constraints
========  ===  ===  =====================  ============  ==============
3d         3    9   vec(A), column-major   12 + 10 m     6 + 9 m
planar     2    4   vec(A), column-major   6 + 5 m       3 + 4 m
compact    2    2   [cos θ, sin θ]         4 + 3 m       1 + 2 m
========  ===  ===  =====================  ============  ==============

In every form A·X = G(X)·ρ with G linear in X, so the position field x_p = N_p q is linear in q and
the mass matrix is constant. A body works on an *active* subset of its modes: every array it returns
is already reduced to the active coordinates (index selection on precomputed matrices).
"""
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from fncf_exu.errors import SettingsError

FORMS = ("3d", "planar", "compact")


@dataclass(frozen=True)
class FormSpec:
    """Dimensions of one FNCF form: space dim d, rotation coords r, A's column length, orthonormality pairs."""
    name: str
    d: int
    r: int
    column_length: int
    orthonormal_pairs: tuple

    def G(self, X):
        """(..., d, r) matrices with A @ X == G(X) @ ρ, for X of shape (..., 2) or (..., 3).

        3D form: G(X) = kron(Xᵀ, I₃) with all three coordinates (z = 0 for a planar mesh). A planar
        form accepts a 3D X only if its z is zero (it cannot carry X_z).
        """
        X = np.asarray(X, dtype=float)
        out = np.zeros(X.shape[:-1] + (self.d, self.r))
        if X.shape[-1] == 3:
            if self.d == 2:
                if np.any(X[..., 2] != 0):
                    raise SettingsError(f"form {self.name!r} is planar and cannot carry z "
                                        f"coordinates (max |z| = {np.abs(X[..., 2]).max():.3g}); use '3d'")
                X = X[..., :2]
            else:
                for axis in range(3):
                    for col in range(3):
                        out[..., axis, 3 * col + axis] = X[..., col]
                return out
        x, y = X[..., 0], X[..., 1]
        if self.name == "compact":
            out[..., 0, 0], out[..., 0, 1] = x, -y
            out[..., 1, 0], out[..., 1, 1] = y, x
        else:  # kron(X^T, I_d) with X padded to d (z = 0 for the planar mesh)
            for axis in range(self.d):
                out[..., axis, axis] = x
                out[..., axis, self.d + axis] = y
        return out

    def rho_of_angle(self, theta):
        """ρ of a rotation by theta about z."""
        c, s = np.cos(theta), np.sin(theta)
        if self.name == "compact":
            return np.array([c, s])
        A = np.eye(self.d)
        A[:2, :2] = [[c, -s], [s, c]]
        return A.flatten(order="F")

    def rotation(self, rho):
        """A as a d×d matrix from ρ."""
        if self.name == "compact":
            c, s = rho
            return np.array([[c, -s], [s, c]])
        return np.asarray(rho).reshape(self.d, self.d, order="F")


FORM_SPECS = {
    "3d": FormSpec("3d", 3, 9, 3, ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))),
    "planar": FormSpec("planar", 2, 4, 2, ((0, 0), (0, 1), (1, 1))),
    "compact": FormSpec("compact", 2, 2, 2, ((0, 0),)),
}


def modal_damping(omega, dampingRatio=0.0, alpha=0.0, beta=0.0):
    """d_k of D = diag(d) on the modal coordinates: 2 ζ_k ω_k + α + β ω_k² (SPEC §12).

    ``dampingRatio`` ζ is one value or one per mode; (``alpha``, ``beta``) is Rayleigh damping on the deformation
    only (mass-normalised modes: α·I + β·Ω², as Exudyn's FFRF interface builds it). The sum of both
    is allowed, as in Exudyn.

    >>> modal_damping(np.array([10.0, 20.0]), 0.05, 1.0, 0.01).tolist()
    [3.0, 7.0]
    """
    omega = np.asarray(omega, dtype=float)
    zeta = np.asarray(dampingRatio, dtype=float)
    if zeta.ndim > 1 or (zeta.ndim == 1 and zeta.size != omega.size):
        raise SettingsError(f"dampingRatio must be one value or one per mode ({omega.size}), got shape {zeta.shape}")
    bad = ~np.isfinite(zeta) | (zeta < 0)
    if np.any(bad):
        raise SettingsError(f"dampingRatio must be finite and >= 0, got {zeta[bad].ravel()[0]!r}"
                            + (f" (mode {int(np.flatnonzero(bad)[0])})" if zeta.ndim else ""))
    for name, value in (("rayleighDamping alpha (mass-proportional)", alpha),
                        ("rayleighDamping beta (stiffness-proportional)", beta)):
        if not (np.isscalar(value) and np.isfinite(value) and value >= 0):
            raise SettingsError(f"{name} must be a finite number >= 0, got {value!r}")
    return 2.0 * zeta * omega + float(alpha) + float(beta) * omega ** 2


def resolve_form(form, planar_scene=True):
    """The cheapest form that is exact for the scene; ``auto`` → ``compact`` for a planar scene."""
    if form == "auto":
        return "compact" if planar_scene else "3d"
    if form not in FORMS:
        raise SettingsError(f"unknown FNCF form {form!r}; choose one of auto, {', '.join(FORMS)}")
    if planar_scene is False and form != "3d":
        raise SettingsError(f"form {form!r} is planar and cannot represent a non-planar scene; use '3d'")
    return form


class Layout:
    """Index bookkeeping of one active mode set inside the full coordinate vector."""

    def __init__(self, spec, n_modes, active_modes):
        self.spec = spec
        self.n_modes = n_modes
        self.active_modes = np.asarray(active_modes, dtype=int)
        d, r, m = spec.d, spec.r, n_modes
        ma = self.active_modes.size
        self.ma = ma
        self.t = np.arange(d)
        self.rho = d + np.arange(r)
        self.delta_full = d + r + self.active_modes
        self.gamma_full = (d + r + m + r * self.active_modes[:, None] + np.arange(r)).ravel()
        self.full_index = np.concatenate([self.t, self.rho, self.delta_full, self.gamma_full])
        # positions inside the reduced vector
        self.nq = d + r + ma * (1 + r)
        self.delta = d + r + np.arange(ma)
        self.gamma = d + r + ma + np.arange(ma * r)
        self.n_orth = len(spec.orthonormal_pairs)
        self.n_bilinear = ma * r
        self.nc = self.n_orth + self.n_bilinear   # body-internal constraints


class FNCFBody:
    """FNCF body of a :class:`~fncf_exu.fem.modal.ModalModel` in one form.

    All full-size matrices are built once here; :meth:`layout` and the ``*_reduced`` methods select.
    """

    def __init__(self, model, form="compact", damping=None):
        if form not in FORM_SPECS:
            raise SettingsError(f"unknown FNCF form {form!r}; choose one of {', '.join(FORMS)}")
        self.model = model
        self.form = form
        self.spec = FORM_SPECS[form]
        dim = getattr(model, "dim", 2)
        if dim == 3 and form != "3d":
            raise SettingsError(f"form {form!r} is planar; a 3D model ({model.n_nodes} nodes with "
                                f"x, y, z) needs form '3d'")
        self.dim = dim
        d, r, m, n = self.spec.d, self.spec.r, model.n_modes, model.n_nodes
        self.d, self.r, self.m, self.n = d, r, m, n
        self.nq_full = d + r + m * (1 + r)
        self.omega = np.asarray(model.omega, dtype=float)
        self.omega2 = self.omega ** 2
        self.phi_max = np.abs(model.mode_vectors()).max(axis=(1, 2))       # max nodal |φ| per mode
        self.radius = float(np.max(np.linalg.norm(model.nodes, axis=1)))
        self._layouts = {}

        # N_p blocks: B = [B_t, B_rho, 0, B_gamma] (d n × nq), built column-wise
        modes = model.mode_vectors()                     # (m, n, dim)
        G_X = self.spec.G(model.nodes)                    # (n, d, r)
        G_phi = self.spec.G(modes)                        # (m, n, d, r)
        B = np.zeros((n, d, self.nq_full))
        B[:, :, :d] = np.eye(d)
        B[:, :, d:d + r] = G_X
        B[:, :, d + r + m:] = G_phi.transpose(1, 2, 0, 3).reshape(n, d, m * r)
        self.B = B.reshape(n * d, self.nq_full)

        if dim == 3:
            # M = Bᵀ M_FE B with the FE mass as given (lumped, consistent, point masses)
            self.mass_full = self.B.T @ np.asarray(model.mass @ self.B)
        else:
            M_scalar_nodes = _nodal_scalar_mass(model.mass)   # kron(M_s, I_2) == mass, SPEC §7
            MB = np.empty_like(self.B).reshape(n, d, -1)
            Bn = B
            for axis in range(d):
                MB[:, axis, :] = M_scalar_nodes @ Bn[:, axis, :]
            self.mass_full = self.B.T @ MB.reshape(n * d, -1)
        self.mass_full = 0.5 * (self.mass_full + self.mass_full.T)
        gamma_rows = d + r + m + np.arange(m * r)
        self.mass_gamma_frame = np.ascontiguousarray(self.mass_full[np.ix_(gamma_rows, np.arange(d + r))])
        self.stiffness_diag_full = np.zeros(self.nq_full)
        self.stiffness_diag_full[d + r:d + r + m] = self.omega ** 2
        # modal damping d_k on q_δ: D δ̇ with δ̇ the body-frame deformation rate (objective)
        self.damping = np.zeros(m) if damping is None else np.asarray(damping, dtype=float).copy()
        if self.damping.shape != (m,) or not np.all(np.isfinite(self.damping)) or np.any(self.damping < 0):
            raise SettingsError(f"damping must be {m} finite values >= 0, got shape {self.damping.shape}")
        self.damping_diag_full = np.zeros(self.nq_full)
        self.damping_diag_full[d + r:d + r + m] = self.damping

    # ---- active sets -------------------------------------------------------------------------
    def layout(self, active_modes=None):
        key = tuple(range(self.m)) if active_modes is None else tuple(int(k) for k in active_modes)
        lay = self._layouts.get(key)
        if lay is None:
            lay = Layout(self.spec, self.m, key)
            lay.mass = self.mass_full[np.ix_(lay.full_index, lay.full_index)]
            lay.stiffness_diag = self.stiffness_diag_full[lay.full_index]
            lay.damping_diag = self.damping_diag_full[lay.full_index]
            self._layouts[key] = lay
        return lay

    # ---- coordinates -------------------------------------------------------------------------
    def initial_coordinates(self, lay, theta=0.0, delta=None):
        """q with the frame at angle theta and modal amplitudes ``delta`` (active modes), consistent."""
        q = np.zeros(lay.nq)
        rho = self.spec.rho_of_angle(theta)
        q[lay.rho] = rho
        if delta is not None:
            delta = np.asarray(delta, dtype=float)
            q[lay.delta] = delta
            q[lay.gamma] = np.outer(delta, rho).ravel()
        return q

    def split(self, lay, q):
        """(t, ρ, δ, Γ) views; Γ has shape (m_active, r)."""
        return q[lay.t], q[lay.rho], q[lay.delta], q[lay.gamma].reshape(lay.ma, self.r)

    # ---- constraints -------------------------------------------------------------------------
    def constraints(self, lay, q):
        """Body-internal constraint values: orthonormality, then bilinear γ_k − δ_k ρ."""
        _, rho, delta, Gam = self.split(lay, q)
        cols = rho.reshape(-1, self.spec.column_length)
        orth = np.array([cols[i] @ cols[j] - (i == j) for i, j in self.spec.orthonormal_pairs])
        bil = Gam - np.outer(delta, rho)
        return np.concatenate([orth, bil.ravel()])

    def constraint_jacobian(self, lay, q):
        """Dense C_q (nc × nq) of the body-internal constraints."""
        _, rho, delta, _ = self.split(lay, q)
        L = self.spec.column_length
        cols = rho.reshape(-1, L)
        Cq = np.zeros((lay.nc, lay.nq), dtype=q.dtype)     # complex q: complex-step derivatives
        for row, (i, j) in enumerate(self.spec.orthonormal_pairs):
            Cq[row, lay.rho[i * L:(i + 1) * L]] += cols[j]
            Cq[row, lay.rho[j * L:(j + 1) * L]] += cols[i]
        rows = lay.n_orth + np.arange(lay.n_bilinear)
        Cq[rows, lay.gamma] = 1.0
        Cq[rows, np.repeat(lay.delta, self.r)] = -np.tile(rho, lay.ma)
        for a in range(self.r):
            Cq[lay.n_orth + a + self.r * np.arange(lay.ma), lay.rho[a]] = -delta
        return Cq

    def constraint_jacobian_T_times(self, lay, q, lam):
        """C_qᵀ λ without forming C_q (the residual's hot path)."""
        _, rho, delta, _ = self.split(lay, q)
        L = self.spec.column_length
        out = np.zeros(lay.nq, dtype=np.result_type(q, lam))
        cols = rho.reshape(-1, L)
        lam_orth = lam[:lay.n_orth]
        Lam = lam[lay.n_orth:].reshape(lay.ma, self.r)
        grad_rho = np.zeros_like(cols)
        for lam_ij, (i, j) in zip(lam_orth, self.spec.orthonormal_pairs):
            grad_rho[i] += lam_ij * cols[j]
            grad_rho[j] += lam_ij * cols[i]
        out[lay.rho] = grad_rho.ravel() - delta @ Lam
        out[lay.delta] = -Lam @ rho
        out[lay.gamma] = Lam.ravel()
        return out

    def constraint_hessian(self, lay, lam):
        """∂(C_qᵀ λ)/∂q: constant in q, linear in λ (all constraints are quadratic or bilinear)."""
        L = self.spec.column_length
        H = np.zeros((lay.nq, lay.nq), dtype=np.result_type(lam, float))
        for lam_ij, (i, j) in zip(lam[:lay.n_orth], self.spec.orthonormal_pairs):
            for a, b in ((i, j), (j, i)):
                H[np.ix_(lay.rho[a * L:(a + 1) * L], lay.rho[b * L:(b + 1) * L])] += lam_ij * np.eye(L)
        Lam = lam[lay.n_orth:].reshape(lay.ma, self.r)
        H[np.ix_(lay.delta, lay.rho)] -= Lam
        H[np.ix_(lay.rho, lay.delta)] -= Lam.T
        return H

    def constraint_velocity_term(self, lay, v):
        """q̇ᵀ H_i q̇ for each body constraint (the acceleration-level term of c̈)."""
        _, rho_d, delta_d, _ = self.split(lay, v)
        cols = rho_d.reshape(-1, self.spec.column_length)
        orth = np.array([2.0 * cols[i] @ cols[j] for i, j in self.spec.orthonormal_pairs])
        return np.concatenate([orth, (-2.0 * np.outer(delta_d, rho_d)).ravel()])

    # ---- loads -------------------------------------------------------------------------------
    def global_load_vector(self, lay, nodes, forces):
        """Q = Σ N_pᵀ f_p for global nodal forces (k, d); constant in q."""
        rows = (np.asarray(nodes)[:, None] * self.d + np.arange(self.d)).ravel()
        return self.B[np.ix_(rows, lay.full_index)].T @ np.asarray(forces, dtype=float).ravel()

    def body_load_matrix(self, lay, nodes, forces_body):
        """P with Q = P ρ for body-frame nodal forces f̄ (k, 2): f = A f̄ = G(f̄) ρ, so ∂Q/∂ρ = P."""
        nodes = np.asarray(nodes)
        fbar = np.asarray(forces_body, dtype=float)
        rows = (nodes[:, None] * self.d + np.arange(self.d)).ravel()
        Gf = self.spec.G(fbar).reshape(-1, self.r)       # (k d, r)
        return self.B[np.ix_(rows, lay.full_index)].T @ Gf

    # ---- energies and recovery ---------------------------------------------------------------
    def coordinate_energy(self, lay, q, v):
        """Seed eq. (3) element-wise on the flexible coordinates [δ; γ], summed per mode (1 + r entries)."""
        flex = slice(self.d + self.r, lay.nq)              # [δ; γ] are the trailing coordinates
        Mf = getattr(lay, "mass_flex", None)
        if Mf is None:
            Mf = lay.mass_flex = np.ascontiguousarray(lay.mass[flex, flex])
        vf, qf = v[flex], q[flex]
        e = 0.5 * vf * (Mf @ vf) + 0.5 * qf * (lay.stiffness_diag[flex] * qf)
        per_mode = e[:lay.ma] + e[lay.ma:].reshape(lay.ma, self.r).sum(axis=1)
        return per_mode

    def modal_energy(self, lay, q, v):
        """Local modal energy ½ δ̇_k² + ½ ω_k² δ_k² per active mode."""
        delta, delta_d = q[lay.delta], v[lay.delta]
        return 0.5 * delta_d ** 2 + 0.5 * (self.omega[lay.active_modes] * delta) ** 2

    def deflection(self, lay, q, node):
        """Body-frame deflection (dim,) of one node: Σ φ_pk δ_k."""
        Phi, k = self.model.Phi, self.dim
        return Phi[k * node:k * node + k, lay.active_modes] @ q[lay.delta]

    def node_set_matrix(self, lay, nodes, weights):
        """(d, nq) matrix W·B of a node-set marker: x̄ = Σ w_i x_i = (W B) q (Exudyn's
        ``MarkerSuperElementPosition``, weights used as given)."""
        nodes = np.asarray(nodes, dtype=int)
        w = np.asarray(weights, dtype=float)
        if nodes.ndim != 1 or w.shape != nodes.shape or nodes.size == 0:
            raise SettingsError(f"node set needs equally long 1D nodes and weights, got "
                                f"{nodes.shape} and {w.shape}")
        if nodes.min() < 0 or nodes.max() >= self.n:
            raise SettingsError(f"node set has nodes outside [0, {self.n}): "
                                f"{nodes[(nodes < 0) | (nodes >= self.n)].tolist()}")
        Bn = self.B[:, lay.full_index].reshape(self.n, self.d, -1)
        return np.einsum("i,ijk->jk", w, Bn[nodes])

    def initial_velocity(self, lay, q, velocity=None, angular_velocity=None, delta_dot=None):
        """q̇ of a free rigid motion at q: ṫ = ``velocity`` (of the frame origin), Ȧ = ω̃A
        (``angular_velocity`` ω, global; a scalar about z in the planar forms), δ̇ = ``delta_dot``,
        γ̇_k = δ̇_k ρ + δ_k ρ̇ (consistent with the bilinear constraints at velocity level)."""
        v = np.zeros(lay.nq)
        _, rho, delta, _ = self.split(lay, q)
        if velocity is not None:
            v[lay.t] = np.asarray(velocity, dtype=float)[:self.d]
        rho_d = np.zeros(self.r)
        if angular_velocity is not None:
            w = np.atleast_1d(np.asarray(angular_velocity, dtype=float))
            if self.form == "compact":
                rho_d = float(w[-1]) * np.array([-rho[1], rho[0]])
            elif self.d == 2:
                A = self.spec.rotation(rho)
                rho_d = (float(w[-1]) * np.array([[0.0, -1.0], [1.0, 0.0]]) @ A).flatten(order="F")
            else:
                wx, wy, wz = (w if w.size == 3 else np.array([0.0, 0.0, w[-1]]))
                W = np.array([[0.0, -wz, wy], [wz, 0.0, -wx], [-wy, wx, 0.0]])
                rho_d = (W @ self.spec.rotation(rho)).flatten(order="F")
        v[lay.rho] = rho_d
        dd = np.zeros(lay.ma) if delta_dot is None else np.asarray(delta_dot, dtype=float)
        v[lay.delta] = dd
        v[lay.gamma] = (np.outer(dd, rho) + np.outer(delta, rho_d)).ravel()
        return v

    def positions(self, lay, q):
        """Deformed global node positions (n, d)."""
        return (self.B[:, lay.full_index] @ q).reshape(self.n, self.d)

    @cached_property
    def mass_total(self):
        return float(self.mass_full[0, 0])


def _nodal_scalar_mass(mass2d):
    """Scalar nodal mass M_s with mass == kron(M_s, I₂) (node-major xy)."""
    M = mass2d.tocsr()
    Ms = M[0::2, 0::2]
    return Ms.tocsr()
