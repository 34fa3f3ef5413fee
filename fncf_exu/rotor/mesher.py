"""The rotor of SPEC §1: geometry and its exact 848/1560 mesh.

The rotor mesh is a constrained Delaunay triangulation, without Steiner points,
of a fixed number of boundary points and a fixed number of relaxed interior
points, so the node and triangle counts are exact (T = 2 I + B for one hole).
"""
import functools
from dataclasses import dataclass

import numpy as np

from fncf_exu.errors import MeshError

from fncf_exu.fem.mesh import TriMesh, orient_ccw  # noqa: F401

PROBE_NODE = 430            # SPEC §1: outer leading corner of the 45° paddle
DEFAULT_N_NODES = 848
DEFAULT_N_BOUNDARY = 136
DEFAULT_N_TRIANGLES = 1560


# --------------------------------------------------------------------------- geometry

@dataclass(frozen=True)
class RotorGeometry:
    """Hub with a bore at the origin and straight paddles with flat tips. SI units."""
    hub_radius: float = 0.030
    bore_radius: float = 0.010
    paddle_width: float = 0.012
    paddle_radius: float = 0.125      # axial distance of the flat tip from the origin
    paddle_angles_deg: tuple = (45.0, 135.0, 225.0, 315.0)

    def __post_init__(self):
        for name in ("hub_radius", "bore_radius", "paddle_width", "paddle_radius"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise MeshError(f"RotorGeometry.{name} must be finite and > 0, got {value!r}")
        if self.bore_radius >= self.hub_radius:
            raise MeshError(f"bore_radius {self.bore_radius!r} must be < hub_radius {self.hub_radius!r}")
        if self.paddle_width >= 2 * self.hub_radius:
            raise MeshError(f"paddle_width {self.paddle_width!r} must be < 2*hub_radius "
                            f"{2 * self.hub_radius!r}")
        if self.paddle_radius <= self.junction_radius:
            raise MeshError(f"paddle_radius {self.paddle_radius!r} must exceed the hub "
                            f"junction radius {self.junction_radius!r}")
        angles = tuple(float(a) for a in self.paddle_angles_deg)
        object.__setattr__(self, "paddle_angles_deg", angles)
        if len(angles) < 1 or not all(np.isfinite(angles)):
            raise MeshError(f"paddle_angles_deg must be a non-empty tuple of finite angles, "
                            f"got {self.paddle_angles_deg!r}")
        # paddles must not touch along the hub: angular gap > full angular width
        half = np.degrees(self.junction_half_angle)
        order = np.argsort(np.mod(angles, 360.0), kind="stable")
        sorted_angles = np.mod(np.asarray(angles)[order], 360.0)
        gaps = np.diff(np.append(sorted_angles, sorted_angles[0] + 360.0))
        for i, gap in enumerate(gaps):
            if gap <= 2 * half * 1.05:
                a, b = angles[order[i]], angles[order[(i + 1) % len(angles)]]
                raise MeshError(f"paddles at {a!r}° and {b!r}° overlap along the hub: gap "
                                f"{gap:.3g}° but each paddle spans {2 * half:.3g}° "
                                f"(paddle_width {self.paddle_width!r})")

    @property
    def n_paddles(self):
        return len(self.paddle_angles_deg)

    @property
    def paddle_length(self):
        """Length along the paddle axis from the hub radius to the tip."""
        return self.paddle_radius - self.hub_radius

    @property
    def junction_half_angle(self):
        """Half the angle the paddle's width subtends on the hub circle."""
        return float(np.arcsin(0.5 * self.paddle_width / self.hub_radius))

    @property
    def junction_radius(self):
        """Axial coordinate where a paddle side meets the hub circle."""
        return float(np.sqrt(self.hub_radius ** 2 - (0.5 * self.paddle_width) ** 2))

    @property
    def area(self):
        """Exact area of the outline (hub annulus + paddles outside the hub)."""
        r, hw = self.hub_radius, 0.5 * self.paddle_width
        # circular segment of the hub cut by the paddle's two side lines
        segment = r ** 2 * np.arcsin(hw / r) + hw * np.sqrt(r ** 2 - hw ** 2)
        outside = 2 * hw * self.paddle_radius - segment
        return float(np.pi * (r ** 2 - self.bore_radius ** 2) + self.n_paddles * outside)

    def signed_distance(self, points):
        """Approximate signed distance (negative inside) of (k, 2) points."""
        p = np.atleast_2d(points)
        radius = np.hypot(p[:, 0], p[:, 1])
        d = radius - self.hub_radius
        for k in range(self.n_paddles):
            e_r, e_t = paddle_frame(self, k)
            s = p @ e_r
            t = p @ e_t
            qs = np.abs(s - 0.5 * self.paddle_radius) - 0.5 * self.paddle_radius
            qt = np.abs(t) - 0.5 * self.paddle_width
            box = (np.hypot(np.maximum(qs, 0), np.maximum(qt, 0))
                   + np.minimum(np.maximum(qs, qt), 0))
            d = np.minimum(d, box)
        return np.maximum(d, self.bore_radius - radius)


def paddle_frame(geometry, paddle):
    """Unit vectors (e_r along the paddle axis, e_t = e_z × e_r, the leading side)."""
    if not 0 <= int(paddle) < geometry.n_paddles or int(paddle) != paddle:
        raise MeshError(f"paddle index {paddle!r} out of range [0, {geometry.n_paddles})")
    a = np.radians(geometry.paddle_angles_deg[int(paddle)])
    return np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])


def paddle_corners(geometry, paddle):
    """(trailing, leading) outer tip corners of a paddle."""
    e_r, e_t = paddle_frame(geometry, paddle)
    tip = geometry.paddle_radius * e_r
    half = 0.5 * geometry.paddle_width * e_t
    return tip - half, tip + half


# --------------------------------------------------------------------------- mesh


def _outline_pieces(geometry):
    """Outer outline as CCW pieces: ("line", start, end) or ("arc", radius, a0, a1).

    Piece ends are the outline's corners, so every corner becomes a node.
    """
    pieces = []
    hw = 0.5 * geometry.paddle_width
    half = geometry.junction_half_angle
    order = np.argsort(np.mod(geometry.paddle_angles_deg, 360.0), kind="stable")
    for i, k in enumerate(order):
        e_r, e_t = paddle_frame(geometry, k)
        junction_trailing = geometry.junction_radius * e_r - hw * e_t
        junction_leading = geometry.junction_radius * e_r + hw * e_t
        corner_trailing, corner_leading = paddle_corners(geometry, k)
        pieces.append(("line", junction_trailing, corner_trailing))
        pieces.append(("line", corner_trailing, corner_leading))
        pieces.append(("line", corner_leading, junction_leading))
        a0 = np.radians(geometry.paddle_angles_deg[k]) + half
        k_next = order[(i + 1) % len(order)]
        a1 = np.radians(geometry.paddle_angles_deg[k_next]) - half
        a1 = a0 + np.mod(a1 - a0, 2 * np.pi)
        pieces.append(("arc", geometry.hub_radius, a0, a1))
    return pieces


def _piece_length(piece):
    if piece[0] == "line":
        return float(np.linalg.norm(piece[2] - piece[1]))
    return float(piece[1] * (piece[3] - piece[2]))


def _piece_points(piece, n_seg):
    """Start point and the n_seg - 1 interior points of a piece (end excluded)."""
    s = np.arange(n_seg) / n_seg
    if piece[0] == "line":
        return piece[1] + s[:, None] * (piece[2] - piece[1])
    a = piece[2] + s * (piece[3] - piece[2])
    return piece[1] * np.column_stack([np.cos(a), np.sin(a)])


def _allocate(targets, minimums, total):
    """Integers >= minimums summing to total, close to targets (largest remainder)."""
    targets = np.asarray(targets, float)
    minimums = np.asarray(minimums, int)
    if minimums.sum() > total:
        raise MeshError(f"n_boundary={total} is too small: the outline needs at least "
                        f"{minimums.sum()} boundary nodes")
    n = np.maximum(np.floor(targets).astype(int), minimums)
    while n.sum() != total:
        if n.sum() < total:
            n[int(np.argmax(targets - n))] += 1
        else:
            excess = np.where(n > minimums, n - targets, -np.inf)
            n[int(np.argmax(excess))] -= 1
    return n


# curved pieces are refined more because their chord error is geometric, not just FE
_CURVED_WEIGHT = 1.5


def _boundary_points(geometry, n_boundary):
    """(points, segments) of the outer loop followed by the bore loop."""
    pieces = _outline_pieces(geometry)
    bore_length = 2 * np.pi * geometry.bore_radius
    lengths = np.array([_piece_length(p) for p in pieces] + [bore_length])
    weights = np.array([_CURVED_WEIGHT if p[0] == "arc" else 1.0 for p in pieces]
                       + [_CURVED_WEIGHT])
    minimums = np.array([2 if p[0] == "arc" else 1 for p in pieces] + [6])
    tip_index = [i for i in range(len(pieces)) if i % 4 == 1]
    minimums[tip_index] = 2     # a node mid-tip keeps the tip corners' angles open
    targets = n_boundary * lengths * weights / np.sum(lengths * weights)
    counts = _allocate(targets, minimums, n_boundary)
    outer = np.vstack([_piece_points(p, c) for p, c in zip(pieces, counts[:-1])])
    a = 2 * np.pi * np.arange(counts[-1]) / counts[-1]
    bore = geometry.bore_radius * np.column_stack([np.cos(a), np.sin(a)])
    n_out = outer.shape[0]
    seg_outer = np.column_stack([np.arange(n_out), (np.arange(n_out) + 1) % n_out])
    seg_bore = n_out + np.column_stack([np.arange(bore.shape[0]),
                                        (np.arange(bore.shape[0]) + 1) % bore.shape[0]])
    return np.vstack([outer, bore]), np.vstack([seg_outer, seg_bore])


def _triangulate(points, segments):
    import triangle
    out = triangle.triangulate({"vertices": points, "segments": segments,
                                "holes": np.array([[0.0, 0.0]])}, "pYQ")
    if out["vertices"].shape[0] != points.shape[0]:
        raise MeshError(f"triangle changed the vertex count from {points.shape[0]} to "
                        f"{out['vertices'].shape[0]}")
    return np.asarray(out["triangles"], dtype=np.int64)


def _hex_lattice(geometry, spacing, margin):
    r = geometry.paddle_radius + geometry.paddle_width
    dy = spacing * np.sqrt(3) / 2
    rows = np.arange(-np.ceil(r / dy), np.ceil(r / dy) + 1)
    cols = np.arange(-np.ceil(r / spacing) - 1, np.ceil(r / spacing) + 2)
    x = cols[None, :] * spacing + 0.5 * spacing * (np.mod(rows, 2)[:, None])
    y = np.broadcast_to(rows[:, None] * dy, x.shape)
    pts = np.column_stack([x.ravel(), y.ravel()])
    return pts[geometry.signed_distance(pts) < -margin * spacing]


def _initial_interior(geometry, n_interior, margin):
    """Hex lattice with spacing tuned so that >= n_interior points fall inside."""
    h = np.sqrt(2 * geometry.area / (np.sqrt(3) * n_interior))
    lo, hi = 0.5 * h, 2.0 * h
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _hex_lattice(geometry, mid, margin).shape[0] >= n_interior:
            lo = mid
        else:
            hi = mid
    pts = _hex_lattice(geometry, lo, margin)
    # drop surplus points nearest the boundary; relaxation closes the gaps
    d = geometry.signed_distance(pts)
    keep = np.sort(np.argsort(d, kind="stable")[:n_interior])
    return pts[keep], lo


def _project_inside(geometry, pts, clearance):
    """Move points so that signed distance <= -clearance (stays clear of the outline)."""
    eps = 1e-3 * clearance
    for _ in range(3):
        d = geometry.signed_distance(pts)
        bad = d > -clearance
        if not np.any(bad):
            break
        q = pts[bad]
        gx = (geometry.signed_distance(q + [eps, 0]) - geometry.signed_distance(q - [eps, 0]))
        gy = (geometry.signed_distance(q + [0, eps]) - geometry.signed_distance(q - [0, eps]))
        g = np.column_stack([gx, gy]) / (2 * eps)
        g /= np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-12)
        pts[bad] = q - (d[bad] + clearance)[:, None] * g
    return pts


def _relax(geometry, boundary, segments, interior, h, n_iter=150, clearance=0.9,
           grade=0.6, grade_depth=1.5):
    """Persson–Strang bar relaxation of the interior points; boundary points fixed.

    Target bar length grows by ``grade`` towards the outline (over ``grade_depth*h``)
    because the boundary spacing is necessarily coarser than the interior spacing at
    the paper's counts; this keeps the boundary fans from producing slivers.
    """
    nb = boundary.shape[0]
    pts = np.vstack([boundary, interior])
    for _ in range(n_iter):
        tri = _triangulate(pts, segments)
        e = np.sort(tri[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        code = np.unique(e[:, 0] * len(pts) + e[:, 1])   # faster than unique(axis=0)
        e = np.column_stack([code // len(pts), code % len(pts)])
        vec = pts[e[:, 1]] - pts[e[:, 0]]
        length = np.linalg.norm(vec, axis=1)
        depth = -geometry.signed_distance(0.5 * (pts[e[:, 0]] + pts[e[:, 1]]))
        size = 1.0 + grade * np.clip(1.0 - depth / (grade_depth * h), 0.0, 1.0)
        target = 1.2 * size * np.sqrt(np.sum(length ** 2) / np.sum(size ** 2))
        force = np.maximum(target - length, 0.0) / length
        fvec = force[:, None] * vec
        total = np.zeros_like(pts)
        np.add.at(total, e[:, 0], -fvec)
        np.add.at(total, e[:, 1], fvec)
        total[:nb] = 0.0
        pts = pts + 0.2 * total
        pts[nb:] = _project_inside(geometry, pts[nb:], clearance * h)
    return pts


def _rcm_order(triangles, n):
    """Reverse Cuthill–McKee order of the node graph (small FE bandwidth)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import reverse_cuthill_mckee
    e = triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    graph = sp.csr_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    graph = (graph + graph.T).tocsr()
    order = np.asarray(reverse_cuthill_mckee(graph, symmetric_mode=True), dtype=np.int64)
    return order


@functools.lru_cache(maxsize=8)   # TriMesh is immutable; relaxation takes ~1 s
def rotor_mesh(geometry=RotorGeometry(), n_nodes=DEFAULT_N_NODES,
               n_boundary=DEFAULT_N_BOUNDARY, probe_node=PROBE_NODE):
    """The rotor of SPEC §1: n_nodes nodes, n_boundary of them on the boundary.

    Triangle count is 2*(n_nodes - n_boundary) + n_boundary (one hole): 1560 by default.
    Node ``probe_node`` is the outer leading tip corner of paddle 0 (45° by default)
    when the mesh has that many nodes.
    """
    n_nodes, n_boundary = int(n_nodes), int(n_boundary)
    n_interior = n_nodes - n_boundary
    if n_boundary < 3 or n_interior < 1:
        raise MeshError(f"need n_boundary >= 3 and n_nodes > n_boundary, got "
                        f"n_nodes={n_nodes}, n_boundary={n_boundary}")
    boundary, segments = _boundary_points(geometry, n_boundary)
    interior, h = _initial_interior(geometry, n_interior, margin=0.6)
    pts = _relax(geometry, boundary, segments, interior, h)
    tri = orient_ccw(pts, _triangulate(pts, segments))
    expected = 2 * n_interior + n_boundary
    if tri.shape[0] != expected:
        raise MeshError(f"triangulation has {tri.shape[0]} triangles, expected {expected} "
                        f"for n_nodes={n_nodes}, n_boundary={n_boundary}")

    order = _rcm_order(tri, n_nodes)
    corner = paddle_corners(geometry, 0)[1]
    corner_old = int(np.argmin(np.linalg.norm(pts - corner, axis=1)))
    if np.linalg.norm(pts[corner_old] - corner) > 1e-12 * geometry.paddle_radius:
        raise MeshError(f"no node at the leading tip corner {corner.tolist()} of paddle 0")
    if probe_node < n_nodes:
        # swap so the corner lands at probe_node, keeping the rest of the RCM order
        pos = int(np.flatnonzero(order == corner_old)[0])
        order[pos], order[probe_node] = order[probe_node], order[pos]
    new_index = np.empty(n_nodes, dtype=np.int64)
    new_index[order] = np.arange(n_nodes)
    nodes = pts[order]
    triangles = new_index[tri]
    # deterministic triangle order: by smallest node index, then the others
    shift = np.argmin(triangles, axis=1)[:, None]
    rolled = np.take_along_axis(triangles, (shift + np.arange(3)) % 3, axis=1)
    triangles = rolled[np.lexsort((rolled[:, 2], rolled[:, 1], rolled[:, 0]))]
    mesh = TriMesh(nodes, triangles)
    if mesh.boundary_nodes().size != n_boundary:
        raise MeshError(f"mesh has {mesh.boundary_nodes().size} boundary nodes, "
                        f"expected n_boundary={n_boundary}")
    return mesh


def paddle_leading_edge_nodes(mesh, geometry, paddle, outer_fraction=0.25):
    """Boundary nodes on a paddle's leading side (t = +w/2) in its outer fraction.

    The fraction is of the paddle length (paddle_radius - hub_radius) along its axis;
    the tip corner is included. Sorted by distance from the tip (corner first).
    """
    if not 0 < outer_fraction <= 1 or not np.isfinite(outer_fraction):
        raise MeshError(f"outer_fraction must lie in (0, 1], got {outer_fraction!r}")
    e_r, e_t = paddle_frame(geometry, paddle)
    b = mesh.boundary_nodes()
    p = mesh.nodes[b]
    s, t = p @ e_r, p @ e_t
    tol = 1e-9 * geometry.paddle_radius
    s_min = geometry.paddle_radius - outer_fraction * geometry.paddle_length
    on = (np.abs(t - 0.5 * geometry.paddle_width) <= tol) & (s >= s_min - tol) \
        & (s <= geometry.paddle_radius + tol)
    picked = b[on]
    return picked[np.argsort(-s[on], kind="stable")]


# --------------------------------------------------------------------------- I/O
