"""Markers: where joints, connectors, loads and sensors attach. Each resolves to an affine map of the
system coordinates (x = J q + c): positions of FNCF nodes, node sets and body points are linear in q."""
from dataclasses import dataclass

import numpy as np

from fncf_exu.errors import SettingsError
from fncf_exu.system.assembly import Affine


class _Marker:
    has_frame = False

    def body(self, mbs):
        return mbs.object_of(self.bodyNumber, self)

    def position(self, mbs):
        """Affine map to the marker's global position."""
        obj = self.body(mbs)
        J, x0 = self._position_map(obj)
        return Affine(mbs.coordinate_index(self.bodyNumber), J, x0)


@dataclass(eq=False)
class MarkerBodyPosition(_Marker):
    """A point fixed in a body's frame (for an FNCF body: the undeformed frame point)."""
    bodyNumber: int
    localPosition: tuple = (0.0, 0.0, 0.0)

    def _position_map(self, obj):
        return obj.position_map(local_position=np.asarray(self.localPosition, dtype=float).ravel()[:obj.dim])


@dataclass(eq=False)
class MarkerBodyRigid(MarkerBodyPosition):
    """A body-fixed frame at a point: position and the body's orientation A."""
    has_frame = True

    def direction(self, mbs, vector):
        """Affine map to A n̄ for a body-frame vector n̄."""
        obj = self.body(mbs)
        Jn, n0 = obj.direction_map(np.asarray(vector, dtype=float).ravel()[:obj.dim])
        return Affine(mbs.coordinate_index(self.bodyNumber), Jn, n0)


@dataclass(eq=False)
class MarkerNodePosition(_Marker):
    """A mesh node of an FNCF body."""
    bodyNumber: int
    nodeNumber: int

    def _position_map(self, obj):
        _check_nodes(obj, [self.nodeNumber], self)
        return obj.position_map(nodes=[self.nodeNumber])


@dataclass(eq=False)
class MarkerSuperElementPosition(_Marker):
    """The weighted mean x̄ = Σ w_i x_i of mesh nodes of an FNCF body (Exudyn's semantics; weights sum to 1)."""
    bodyNumber: int
    meshNodeNumbers: tuple
    weightingFactors: tuple = None

    def _position_map(self, obj):
        nodes = np.asarray(self.meshNodeNumbers, dtype=int).ravel()
        _check_nodes(obj, nodes, self)
        w = np.full(nodes.size, 1.0 / nodes.size) if self.weightingFactors is None else \
            np.asarray(self.weightingFactors, dtype=float).ravel()
        if w.shape != nodes.shape or not np.all(np.isfinite(w)):
            raise SettingsError(f"MarkerSuperElementPosition: {w.size} weighting factors for {nodes.size} nodes")
        if abs(w.sum() - 1.0) > 1e-12:
            raise SettingsError(f"MarkerSuperElementPosition weighting factors must sum to 1, got {float(w.sum())!r}")
        return obj.position_map(nodes=nodes, weights=w)


@dataclass(eq=False)
class MarkerSuperElementRigid(MarkerSuperElementPosition):
    """A node set's weighted mean position with the FNCF body's frame orientation A (the frame moves with
    the body's mean rotation; its deformation rotation at the set is not included)."""
    has_frame = True

    def direction(self, mbs, vector):
        return MarkerBodyRigid.direction(self, mbs, vector)


@dataclass(eq=False)
class MarkerBodyCoordinate:
    """One coordinate of a body (for coordinate constraints and springs); on ground: the constant 0."""
    bodyNumber: int
    coordinate: int

    def position(self, mbs):
        obj = mbs.object_of(self.bodyNumber, self)
        n = obj.n_coordinates
        if n == 0:
            return Affine(np.zeros(0, dtype=np.int64), np.zeros((1, 0)), np.zeros(1))
        if not 0 <= int(self.coordinate) < n:
            raise SettingsError(f"MarkerBodyCoordinate: coordinate {self.coordinate!r} is not in 0..{n - 1} of "
                                f"body {self.bodyNumber}")
        return Affine(mbs.coordinate_index(self.bodyNumber)[[int(self.coordinate)]], np.ones((1, 1)), np.zeros(1))


def _check_nodes(obj, nodes, marker):
    n = getattr(getattr(obj, "model", None), "n_nodes", None)
    if n is None:
        raise SettingsError(f"{type(marker).__name__} needs an FNCF body with a mesh, body {marker.bodyNumber} is "
                            f"{type(obj).__name__}")
    nodes = np.asarray(nodes, dtype=int)
    bad = nodes[(nodes < 0) | (nodes >= n)]
    if bad.size:
        raise SettingsError(f"{type(marker).__name__}: node {int(bad[0])} is not in the mesh of body "
                            f"{marker.bodyNumber} (nodes 0..{n - 1})")
