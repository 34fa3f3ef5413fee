"""``ObjectFNCF``: a flexible body in flexible natural coordinates (SPEC §2–3), as a system item.

Its equations: the constant mass Bᵀ M_FE B, the modal stiffness diag(ω²) and damping on q_δ, and the
internal constraints (orthonormality of A, γ_k = δ_k ρ), all written as the assembler's terms.
"""
from dataclasses import dataclass

import numpy as np

from fncf_exu.errors import SettingsError
from fncf_exu.items.body_fncf import FNCFBody, modal_damping, resolve_form


@dataclass(eq=False)
class ObjectFNCF:
    """An FNCF flexible body of ``model`` in ``form`` (auto | 3d | planar | compact).

    Initial state: ``referencePosition`` (of the body frame's origin), ``referenceRotation`` (angle about z,
    planar), ``initialVelocity``, ``initialAngularVelocity`` (about z; a free spin), and the modal
    ``initialModalCoordinates`` / ``initialModalVelocities`` (all modes).
    Damping on the modal coordinates (objective: a body-frame deformation rate): ``dampingRatio`` ζ (one value
    or one per mode, D = diag(2 ζ_k ω_k)) and/or ``rayleighDamping`` (α, β): D = α I + β diag(ω²).
    """
    model: object
    form: str = "auto"
    initialModalCoordinates: np.ndarray = None
    initialModalVelocities: np.ndarray = None
    referencePosition: tuple = None
    referenceRotation: float = 0.0
    initialVelocity: tuple = None
    initialAngularVelocity: float = 0.0
    dampingRatio: object = 0.0
    rayleighDamping: tuple = (0.0, 0.0)

    kind = "fncf"
    flexible = True

    # ---- set up at Assemble ---------------------------------------------------------------------
    def resolve(self, planar_scene):
        self.body = FNCFBody(self.model, resolve_form(self.form, planar_scene))
        self.spec, self.dim = self.body.spec, self.body.d
        return self

    def modal_damping(self):
        """d_k of D = diag(d) on the modal coordinates (all modes)."""
        alpha, beta = self.rayleighDamping
        return modal_damping(self.model.omega, self.dampingRatio, alpha, beta)

    @property
    def n_coordinates(self):
        return self.body.nq_full

    def layout(self):
        return self.body.layout(None)

    # ---- equations ------------------------------------------------------------------------------
    def assemble(self, asm, idx):
        body, lay = self.body, self.layout()
        asm.add_mass(idx, body.mass_full)
        delta = idx[lay.delta]
        asm.add_stiffness(delta, delta, np.diag(body.omega2))
        d = self.modal_damping()
        if np.any(d):
            asm.add_damping(delta, delta, np.diag(d))
        spec, L = body.spec, body.spec.column_length
        rows = asm.new_rows(lay.nc, self)
        rho = idx[lay.rho]
        for p, (i, j) in enumerate(spec.orthonormal_pairs):
            asm.constraint_quadratic(rows[p], rho[i * L:(i + 1) * L], rho[j * L:(j + 1) * L], 1.0)
            if i == j:
                asm.constraint_constant(rows[p], -1.0)
        bil = rows[lay.n_orth:]                               # row m·r + a: γ_{m,a} − δ_m ρ_a
        m, r = lay.ma, body.r
        asm.constraint_linear(bil, idx[lay.gamma], 1.0)
        asm.constraint_quadratic(bil, np.repeat(delta, r), np.tile(rho, m), -1.0)
        self.rows = rows

    def initial_coordinates(self):
        body, lay, spec = self.body, self.layout(), self.body.spec
        m = body.m
        delta = np.zeros(m) if self.initialModalCoordinates is None else _vector(self.initialModalCoordinates, m,
                                                                                 "initialModalCoordinates")
        delta_dot = np.zeros(m) if self.initialModalVelocities is None else _vector(self.initialModalVelocities, m,
                                                                                    "initialModalVelocities")
        theta = float(self.referenceRotation)
        q = body.initial_coordinates(lay, theta, delta)
        w = np.atleast_1d(np.asarray(self.initialAngularVelocity, dtype=float))
        if w.size not in (1, 3) or not np.all(np.isfinite(w)) or (body.d == 2 and w.size == 3 and np.any(w[:2])):
            raise SettingsError(f"initialAngularVelocity must be finite: a scalar about z (or [0, 0, ωz]) in a planar "
                                f"scene, a 3-vector in 3D; got {self.initialAngularVelocity!r}")
        v = body.initial_velocity(lay, q, None, w, delta_dot)
        if self.referencePosition is not None:
            q[lay.t] += _vector(self.referencePosition, body.d, "referencePosition", allow_shorter=True)
        if self.initialVelocity is not None:
            v[lay.t] += _vector(self.initialVelocity, body.d, "initialVelocity", allow_shorter=True)
        return q, v

    # ---- what markers and loads need ------------------------------------------------------------
    def position_map(self, local_position=None, nodes=None, weights=None):
        """(J, x0) with the global position x = J q_body + x0 of a body point, a node or a weighted node set."""
        body, lay = self.body, self.layout()
        d = body.d
        if nodes is not None:
            nodes = np.atleast_1d(np.asarray(nodes, dtype=int))
            weights = np.ones(nodes.size) if weights is None else np.asarray(weights, dtype=float)
            B = body.B.reshape(body.n, d, body.nq_full)
            J = np.einsum("k,kcq->cq", weights, B[nodes])
            return J, np.zeros(d)
        X = np.zeros(d)
        X[:len(local_position)] = local_position
        J = np.zeros((d, lay.nq))
        J[:, lay.t] = np.eye(d)
        J[:, lay.rho] = frame_G(body.spec, X)
        return J, np.zeros(d)

    def direction_map(self, direction):
        """(Jn, n0) with A n̄ = Jn q_body + n0 for a body-frame direction n̄."""
        lay = self.layout()
        Jn = np.zeros((self.dim, lay.nq))
        Jn[:, lay.rho] = frame_G(self.body.spec, _vector(direction, self.dim, "direction", True))
        return Jn, np.zeros(self.dim)

    def rotation_index(self):
        return self.layout().rho

    def translation_index(self):
        return self.layout().t

    def mass_matrix_local(self):
        return self.body.mass_full

    def flexible_index(self):
        lay = self.layout()
        return np.concatenate([lay.delta, lay.gamma])

    def rotating_pairs(self):
        """Coordinate index pairs (x, y) that turn with the frame about z (local), for the equivariance reuse."""
        lay, L = self.layout(), self.body.spec.column_length
        xs = [lay.t[0]] + list(lay.rho[0::L]) + list(lay.gamma[0::L])
        return np.array(xs, dtype=int)

    def rotating_rows(self):
        lay, L = self.layout(), self.body.spec.column_length
        return self.rows[lay.n_orth + np.arange(0, lay.n_bilinear, L)]


def frame_G(spec, X):
    """G with A X = G ρ for one body-frame vector X (all of its coordinates, z included in 3D)."""
    if spec.d == 3:
        return np.kron(np.asarray(X, dtype=float)[:3], np.eye(3))
    return spec.G(np.asarray(X, dtype=float)[None, :2])[0]


def _rotation_rate(spec, theta):
    """dρ/dθ for a rotation about z."""
    c, s = np.cos(theta), np.sin(theta)
    if spec.name == "compact":
        return np.array([-s, c])
    dA = np.zeros((spec.d, spec.d))
    dA[:2, :2] = [[-s, -c], [c, -s]]
    return dA.flatten(order="F")


def _vector(value, n, name, allow_shorter=False):
    v = np.asarray(value, dtype=float).ravel()
    if allow_shorter and v.size < n:
        v = np.concatenate([v, np.zeros(n - v.size)])
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise SettingsError(f"{name} must be {n} finite values, got {value!r}")
    return v
