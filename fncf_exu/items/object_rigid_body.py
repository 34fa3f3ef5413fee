"""Rigid bodies in natural coordinates: q = [t, ρ] with x = t + A X = t + G(X) ρ, so the mass matrix is
constant. Planar: ρ = [cos θ, sin θ] with c² + s² = 1; 3D: ρ = vec(A) with six orthonormality constraints."""
from dataclasses import dataclass

import numpy as np

from fncf_exu.errors import SettingsError
from fncf_exu.items.body_fncf import FORM_SPECS
from fncf_exu.items.object_fncf import _rotation_rate, _vector, frame_G


class _NaturalRigidBody:
    """Shared equations of the planar and 3D rigid body (a frame without modes)."""
    kind = "rigid"
    flexible = False

    def resolve(self, planar_scene):
        m = float(self.physicsMass)
        if not (np.isfinite(m) and m > 0):
            raise SettingsError(f"{type(self).__name__}.physicsMass must be finite and > 0, got {self.physicsMass!r}")
        d = self.dim
        self.com = _vector(self.physicsCenterOfMass if self.physicsCenterOfMass is not None else np.zeros(d), d,
                           "physicsCenterOfMass", allow_shorter=True)
        r = self.spec.r
        self.nq = d + r
        self.t_idx, self.rho_idx = np.arange(d), d + np.arange(r)
        M = np.zeros((self.nq, self.nq))
        M[:d, :d] = m * np.eye(d)
        Gc = frame_G(self.spec, self.com)
        M[:d, d:] = m * Gc
        M[d:, :d] = m * Gc.T
        M[d:, d:] = self._rotational_mass(m)
        self.mass_local = M
        return self

    @property
    def n_coordinates(self):
        return self.nq

    def assemble(self, asm, idx):
        asm.add_mass(idx, self.mass_local)
        spec, L = self.spec, self.spec.column_length
        self.rows = rows = asm.new_rows(len(spec.orthonormal_pairs), self)
        rho = idx[self.rho_idx]
        for p, (i, j) in enumerate(spec.orthonormal_pairs):
            asm.constraint_quadratic(rows[p], rho[i * L:(i + 1) * L], rho[j * L:(j + 1) * L], 1.0)
            if i == j:
                asm.constraint_constant(rows[p], -1.0)

    def position_map(self, local_position=None, nodes=None, weights=None):
        if nodes is not None:
            raise SettingsError(f"{type(self).__name__} has no mesh nodes; use a body position marker")
        J = np.zeros((self.dim, self.nq))
        J[:, self.t_idx] = np.eye(self.dim)
        J[:, self.rho_idx] = frame_G(self.spec, _vector(local_position, self.dim, "localPosition", True))
        return J, np.zeros(self.dim)

    def direction_map(self, direction):
        J = np.zeros((self.dim, self.nq))
        J[:, self.rho_idx] = frame_G(self.spec, _vector(direction, self.dim, "direction", True))
        return J, np.zeros(self.dim)

    def rotation_index(self):
        return self.rho_idx

    def translation_index(self):
        return self.t_idx

    def mass_matrix_local(self):
        return self.mass_local

    def flexible_index(self):
        return np.zeros(0, dtype=int)


@dataclass(eq=False)
class ObjectRigidBody2D(_NaturalRigidBody):
    """Planar rigid body: mass, inertia about its centre of mass, reference point at ``referencePosition``
    with angle ``referenceRotation``; ``physicsCenterOfMass`` in the body frame (default the reference point)."""
    physicsMass: float
    physicsInertia: float
    referencePosition: tuple = (0.0, 0.0)
    referenceRotation: float = 0.0
    initialVelocity: tuple = (0.0, 0.0)
    initialAngularVelocity: float = 0.0
    physicsCenterOfMass: tuple = None

    dim = 2
    spec = FORM_SPECS["compact"]

    def _rotational_mass(self, m):
        J = float(self.physicsInertia)
        if not (np.isfinite(J) and J > 0):
            raise SettingsError(f"ObjectRigidBody2D.physicsInertia must be finite and > 0, got {self.physicsInertia!r}")
        # ∫ G(X)ᵀ G(X) dm = (J_com + m |c|²) I₂ for the compact G
        return (J + m * float(self.com @ self.com)) * np.eye(2)

    def initial_coordinates(self):
        theta, w = float(self.referenceRotation), float(self.initialAngularVelocity)
        q = np.concatenate([_vector(self.referencePosition, 2, "referencePosition"), self.spec.rho_of_angle(theta)])
        v = np.concatenate([_vector(self.initialVelocity, 2, "initialVelocity"), w * _rotation_rate(self.spec, theta)])
        return q, v


@dataclass(eq=False)
class ObjectRigidBody(_NaturalRigidBody):
    """3D rigid body: mass, inertia tensor about its centre of mass (3×3, body frame), reference point at
    ``referencePosition``, orientation ``referenceRotationMatrix``, velocity and body angular velocity."""
    physicsMass: float
    physicsInertia: np.ndarray
    referencePosition: tuple = (0.0, 0.0, 0.0)
    referenceRotationMatrix: np.ndarray = None
    initialVelocity: tuple = (0.0, 0.0, 0.0)
    initialAngularVelocity: tuple = (0.0, 0.0, 0.0)      # global frame, as Exudyn's
    physicsCenterOfMass: tuple = None

    dim = 3
    spec = FORM_SPECS["3d"]

    def _rotational_mass(self, m):
        Jc = np.asarray(self.physicsInertia, dtype=float)
        if Jc.shape != (3, 3) or not np.all(np.isfinite(Jc)) or np.any(np.linalg.eigvalsh(0.5 * (Jc + Jc.T)) <= 0):
            raise SettingsError(f"ObjectRigidBody.physicsInertia must be a finite positive definite 3x3 matrix, "
                                f"got {self.physicsInertia!r}")
        c = self.com
        J_ref = Jc + m * (float(c @ c) * np.eye(3) - np.outer(c, c))
        E = 0.5 * np.trace(J_ref) * np.eye(3) - J_ref          # ∫ X Xᵀ dm
        return np.kron(E, np.eye(3))

    def initial_coordinates(self):
        A = np.eye(3) if self.referenceRotationMatrix is None else np.asarray(self.referenceRotationMatrix, float)
        if A.shape != (3, 3) or not np.allclose(A.T @ A, np.eye(3), atol=1e-12) or np.linalg.det(A) <= 0:
            raise SettingsError(f"referenceRotationMatrix must be a rotation matrix, got {self.referenceRotationMatrix!r}")
        w = _vector(self.initialAngularVelocity, 3, "initialAngularVelocity")
        W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        q = np.concatenate([_vector(self.referencePosition, 3, "referencePosition"), A.flatten(order="F")])
        v = np.concatenate([_vector(self.initialVelocity, 3, "initialVelocity"), (W @ A).flatten(order="F")])
        return q, v
