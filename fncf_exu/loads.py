"""Prescribed drive and body-frame nodal loads (rotor-cyclic, SPEC §1)."""
import math
from dataclasses import dataclass

import numpy as np

from fncf_exu.errors import LoadError, SettingsError


@dataclass(frozen=True)
class RotorDrive:
    """Prescribed rotation angle: rest, linear ramp of ω from ``t_start`` to ``t_full``, then constant.

    >>> drive = RotorDrive()
    >>> round(drive.angular_velocity(0.25), 6), round(drive.angular_velocity(0.5), 6)
    (5.235988, 10.471976)
    >>> drive.angle(0.1)
    0.0
    """
    omega_max: float = 100.0 * 2.0 * np.pi / 60.0   # 100 rpm, SPEC §1
    t_start: float = 0.2
    t_full: float = 0.3

    def __post_init__(self):
        if not (np.isfinite(self.omega_max) and 0 <= self.t_start < self.t_full):
            raise SettingsError(f"drive needs finite omega_max and 0 <= t_start < t_full, got "
                                f"omega_max={self.omega_max!r}, t_start={self.t_start!r}, t_full={self.t_full!r}")

    def angular_acceleration(self, t):
        return self.omega_max / (self.t_full - self.t_start) if self.t_start <= t < self.t_full else 0.0

    def angular_velocity(self, t):
        ramp = self.t_full - self.t_start
        if t < self.t_start:
            return 0.0
        if t < self.t_full:
            return self.omega_max * (t - self.t_start) / ramp
        return self.omega_max

    def angle(self, t):
        ramp = self.t_full - self.t_start
        if t < self.t_start:
            return 0.0
        if t < self.t_full:
            return 0.5 * self.omega_max * (t - self.t_start) ** 2 / ramp
        return 0.5 * self.omega_max * ramp + self.omega_max * (t - self.t_full)


@dataclass(frozen=True, eq=False)
class NodalLoad:
    """A body-frame force ``magnitude(t) * direction`` spread over ``nodes`` with ``weights`` (sum 1)."""
    nodes: np.ndarray
    weights: np.ndarray
    direction: np.ndarray          # body-frame unit vector (2,)
    magnitude: object              # callable t -> float [N]

    def __post_init__(self):
        nodes = np.asarray(self.nodes, dtype=int)
        weights = np.asarray(self.weights, dtype=float)
        direction = np.asarray(self.direction, dtype=float)
        if nodes.ndim != 1 or nodes.size == 0 or nodes.shape != weights.shape:
            raise LoadError(f"nodes and weights must be equal-length 1D arrays, got {nodes.shape} and {weights.shape}")
        if not np.all(np.isfinite(weights)) or not np.isclose(weights.sum(), 1.0):
            raise LoadError(f"load weights must be finite and sum to 1, got sum {weights.sum()!r}")
        if direction.shape != (2,) or not np.all(np.isfinite(direction)):
            raise LoadError(f"load direction must be a finite 2-vector, got {direction!r}")
        object.__setattr__(self, "nodes", nodes)
        object.__setattr__(self, "weights", weights)
        object.__setattr__(self, "direction", direction / np.linalg.norm(direction))

    def value(self, t):
        """Force magnitude at time t; a NaN/inf load is an error, not a silent NaN state."""
        f = float(self.magnitude(t))
        if not math.isfinite(f):
            raise LoadError(f"load on nodes {self.nodes.tolist()} is not finite at t={t!r}: {f!r}")
        return f

    def nodal_forces(self, t):
        """(k, 2) body-frame nodal forces at time t."""
        return self.value(t) * self.weights[:, None] * self.direction[None, :]


@dataclass(frozen=True)
class CyclicForce:
    """F_j(t) = F0 · ½(1 − cos(2π f_c t + j π/2)), SPEC §1."""
    F0: float = 10.0
    frequency: float = 20.0
    phase_index: int = 0

    def __call__(self, t):
        return self.F0 * 0.5 * (1.0 - math.cos(2.0 * math.pi * self.frequency * t + self.phase_index * math.pi / 2))


def rotor_cyclic_loads(mesh, geometry, F0=10.0, frequency=20.0, outer_fraction=0.25):
    """The four paddle loads of rotor-cyclic (SPEC §1): normal to each paddle, against the rotation,
    spread evenly over the leading-edge boundary nodes of its outer 25 %."""
    from fncf_exu.mesh import paddle_frame, paddle_leading_edge_nodes
    loads = []
    for j in range(geometry.n_paddles):
        nodes = paddle_leading_edge_nodes(mesh, geometry, j, outer_fraction)
        if nodes.size == 0:
            raise LoadError(f"paddle {j} has no leading-edge boundary nodes in its outer {outer_fraction:.0%}")
        _, e_t = paddle_frame(geometry, j)
        loads.append(NodalLoad(nodes, np.full(nodes.size, 1.0 / nodes.size), -e_t,
                               CyclicForce(F0, frequency, j)))
    return loads


class ContactMapper:
    """Maps point forces on the rotor's surface onto its boundary nodes, conserving the resultant force
    and the moment about the reference point (the origin) exactly.

    A force f at p goes to the nearest boundary edge (i, j): linear edge shape functions at the
    projection p* give (1−s) f and s f; the moment (p − p*) × f that the projection misses is put back
    as a couple ±ΔM e⊥/|e|² on the same two nodes.

    >>> import numpy as np
    >>> nodes = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    >>> mapper = ContactMapper(nodes, [(0, 1), (1, 2), (2, 0)])
    >>> idx, f = mapper.map(np.array([[0.25, -0.01]]), np.array([[0.0, 2.0]]))
    >>> np.allclose(f.sum(axis=0), [0.0, 2.0])
    True
    >>> bool(np.isclose((nodes[idx, 0] * f[:, 1] - nodes[idx, 1] * f[:, 0]).sum(), 0.25 * 2.0))
    True
    """

    def __init__(self, nodes, boundary_edges):
        self.nodes = np.asarray(nodes, dtype=float)
        edges = np.asarray(boundary_edges, dtype=int)
        self.i, self.j = edges[:, 0], edges[:, 1]
        self.a = self.nodes[self.i]
        self.e = self.nodes[self.j] - self.a
        self.e2 = np.einsum("kc,kc->k", self.e, self.e)
        if np.any(self.e2 <= 0):
            raise LoadError(f"boundary edge {int(np.argmin(self.e2))} has zero length")
        self.boundary_nodes = np.unique(edges)
        from scipy.spatial import cKDTree
        self._midpoints = cKDTree(self.a + 0.5 * self.e)
        self._candidates = min(4, edges.shape[0])

    def map(self, points, forces):
        """(nodes (2k,), nodal forces (2k, 2)) for body-frame contact ``points`` and ``forces`` (k, 2)."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        forces = np.asarray(forces, dtype=float).reshape(-1, 2)
        if not (np.all(np.isfinite(points)) and np.all(np.isfinite(forces))):
            raise LoadError("contact points or forces are not finite")
        # nearest edge among the few with the nearest midpoints (any edge conserves; this one is local)
        _, near = self._midpoints.query(points, k=self._candidates)
        near = near.reshape(points.shape[0], -1)
        rel = points[:, None, :] - self.a[near]                                 # (k, candidates, 2)
        e_near = self.e[near]
        s = np.clip(np.einsum("pkc,pkc->pk", rel, e_near) / self.e2[near], 0.0, 1.0)
        gap = rel - s[..., None] * e_near
        best = np.argmin(np.einsum("pkc,pkc->pk", gap, gap), axis=1)
        rows = np.arange(points.shape[0])
        edge, s = near[rows, best], s[rows, best]
        e, e2 = self.e[edge], self.e2[edge]
        projected = self.a[edge] + s[:, None] * e
        d = points - projected
        missing = d[:, 0] * forces[:, 1] - d[:, 1] * forces[:, 0]              # (p − p*) × f
        couple = (missing / e2)[:, None] * np.column_stack([-e[:, 1], e[:, 0]])
        f_i = (1.0 - s)[:, None] * forces - couple
        f_j = s[:, None] * forces + couple
        return np.concatenate([self.i[edge], self.j[edge]]), np.concatenate([f_i, f_j])
