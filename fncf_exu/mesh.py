"""2D triangle meshes: the rotor of SPEC §1, validation, and meshio input.

The rotor mesh is a constrained Delaunay triangulation, without Steiner points,
of a fixed number of boundary points and a fixed number of relaxed interior
points, so the node and triangle counts are exact (T = 2 I + B for one hole).
"""
import functools
from dataclasses import dataclass, field

import numpy as np

from fncf_exu.errors import MeshError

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

@dataclass(frozen=True, eq=False)
class TriMesh:
    """Linear triangles; ``triangles`` are counter-clockwise. Validated on construction."""
    nodes: np.ndarray       # (n, 2) float
    triangles: np.ndarray   # (t, 3) int
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        nodes = np.array(self.nodes, dtype=float, copy=True)
        tri = np.asarray(self.triangles)
        if tri.size and not np.issubdtype(tri.dtype, np.integer):
            if not np.all(np.isfinite(tri)) or np.any(tri != np.round(tri)):
                raise MeshError("triangle indices must be integers")
        tri = np.array(tri, dtype=np.int64, copy=True)
        nodes.setflags(write=False)
        tri.setflags(write=False)
        object.__setattr__(self, "nodes", nodes)
        object.__setattr__(self, "triangles", tri)
        check_mesh(nodes, tri)

    @property
    def n_nodes(self):
        return self.nodes.shape[0]

    @property
    def n_triangles(self):
        return self.triangles.shape[0]

    def triangle_areas(self):
        return _signed_areas(self.nodes, self.triangles)

    @property
    def area(self):
        return float(self.triangle_areas().sum())

    def edges(self):
        """Unique undirected edges (e, 2), each sorted i < j."""
        if "edges" not in self._cache:
            e = np.sort(self.triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
            self._cache["edges"] = np.unique(e, axis=0)
        return self._cache["edges"]

    def boundary_edges(self):
        """Boundary edges (i, j) oriented as in their triangle: outer loop CCW, holes CW."""
        if "boundary_edges" not in self._cache:
            directed = self.triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
            key = np.sort(directed, axis=1)
            _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
            once = directed[counts[inverse.ravel()] == 1]
            once = once[np.lexsort((once[:, 1], once[:, 0]))]
            self._cache["boundary_edges"] = [(int(i), int(j)) for i, j in once]
        return list(self._cache["boundary_edges"])

    def boundary_nodes(self):
        """Sorted indices of the nodes on the boundary."""
        edges = self.boundary_edges()
        if not edges:
            return np.zeros(0, dtype=np.int64)
        return np.unique(np.asarray(edges, dtype=np.int64))

    def edge_length_mean(self):
        e = self.edges()
        return float(np.linalg.norm(self.nodes[e[:, 0]] - self.nodes[e[:, 1]], axis=1).mean())

    def angles_deg(self):
        """(t, 3) interior angles of every triangle, degrees."""
        p = self.nodes[self.triangles]
        out = np.empty(self.triangles.shape)
        for k in range(3):
            a = p[:, (k + 1) % 3] - p[:, k]
            b = p[:, (k + 2) % 3] - p[:, k]
            cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
            out[:, k] = np.degrees(np.arctan2(np.abs(cross), np.einsum("ij,ij->i", a, b)))
        return out

    def min_angle_deg(self):
        return float(self.angles_deg().min())


def _signed_areas(nodes, triangles):
    p = nodes[triangles]
    a = p[:, 1] - p[:, 0]
    b = p[:, 2] - p[:, 0]
    return 0.5 * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])


def orient_ccw(nodes, triangles):
    """Triangles with clockwise ones flipped to counter-clockwise."""
    tri = np.array(triangles, dtype=np.int64, copy=True)
    if tri.size:
        cw = _signed_areas(np.asarray(nodes, dtype=float), tri) < 0
        tri[cw] = tri[cw][:, [0, 2, 1]]
    return tri


def check_mesh(mesh, triangles=None, degenerate_rtol=1e-8, duplicate_rtol=1e-12):
    """Raise MeshError unless the mesh is usable for FE.

    Accepts a TriMesh or (nodes, triangles) arrays.
    """
    if triangles is None:
        nodes, triangles = mesh.nodes, mesh.triangles
    else:
        nodes = mesh
    nodes = np.asarray(nodes, dtype=float)
    tri = np.asarray(triangles)
    if nodes.ndim != 2 or nodes.shape[1] != 2 or nodes.shape[0] < 3:
        raise MeshError(f"nodes must have shape (n >= 3, 2), got {nodes.shape}")
    if tri.ndim != 2 or tri.shape[1] != 3 or tri.shape[0] < 1:
        raise MeshError(f"triangles must have shape (t >= 1, 3), got {tri.shape}")
    bad = np.flatnonzero(~np.all(np.isfinite(nodes), axis=1))
    if bad.size:
        raise MeshError(f"node {bad[0]} has non-finite coordinates {nodes[bad[0]].tolist()}")
    n = nodes.shape[0]
    out = np.flatnonzero(np.any((tri < 0) | (tri >= n), axis=1))
    if out.size:
        raise MeshError(f"triangle {out[0]} has node indices {tri[out[0]].tolist()} "
                        f"outside [0, {n})")
    repeated = np.flatnonzero((tri[:, 0] == tri[:, 1]) | (tri[:, 1] == tri[:, 2])
                              | (tri[:, 0] == tri[:, 2]))
    if repeated.size:
        raise MeshError(f"triangle {repeated[0]} is degenerate: repeated node in "
                        f"{tri[repeated[0]].tolist()}")
    area = _signed_areas(nodes, tri)
    mean = np.abs(area).mean()
    tiny = np.flatnonzero(np.abs(area) <= degenerate_rtol * mean)
    if tiny.size:
        raise MeshError(f"triangle {tiny[0]} {tri[tiny[0]].tolist()} is degenerate: area "
                        f"{area[tiny[0]]:.3g} vs mean {mean:.3g}")
    inverted = np.flatnonzero(area < 0)
    if inverted.size:
        raise MeshError(f"triangle {inverted[0]} {tri[inverted[0]].tolist()} is inverted "
                        f"(clockwise, area {area[inverted[0]]:.3g}); "
                        f"{inverted.size} inverted in total")
    size = float(np.linalg.norm(nodes.max(axis=0) - nodes.min(axis=0)))
    from scipy.spatial import cKDTree
    pairs = cKDTree(nodes).query_pairs(duplicate_rtol * size, output_type="ndarray")
    if len(pairs):
        i, j = sorted(pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))][0])
        raise MeshError(f"nodes {i} and {j} coincide at {nodes[i].tolist()}")
    used = np.zeros(n, dtype=bool)
    used[tri.ravel()] = True
    unused = np.flatnonzero(~used)
    if unused.size:
        raise MeshError(f"node {unused[0]} is not used by any triangle "
                        f"({unused.size} unused in total)")
    _check_edges(tri)


def _check_edges(tri):
    """Edges shared by more than two triangles, and components via shared edges."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components
    t = tri.shape[0]
    key = np.sort(tri[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    uniq, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    over = np.flatnonzero(counts > 2)
    if over.size:
        raise MeshError(f"edge {uniq[over[0]].tolist()} is shared by {counts[over[0]]} triangles")
    owner = np.repeat(np.arange(t), 3)
    order = np.argsort(inverse, kind="stable")
    edge_sorted, owner_sorted = inverse[order], owner[order]
    same = edge_sorted[1:] == edge_sorted[:-1]
    a, b = owner_sorted[:-1][same], owner_sorted[1:][same]
    graph = sp.coo_matrix((np.ones(a.size), (a, b)), shape=(t, t))
    n_comp, labels = connected_components(graph, directed=False)
    if n_comp > 1:
        sizes = np.bincount(labels)
        raise MeshError(f"mesh is disconnected: {n_comp} components connected through shared "
                        f"edges (triangles per component {sizes.tolist()})")


# --------------------------------------------------------------------------- rotor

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

def read_mesh(path):
    """Read any meshio-readable planar triangle mesh; triangles are oriented CCW."""
    import meshio
    try:
        m = meshio.read(path)
    except Exception as exc:  # meshio raises many types; keep the cause
        raise MeshError(f"cannot read mesh file {str(path)!r}: {exc}") from exc
    points = np.asarray(m.points, dtype=float)
    if points.ndim != 2 or points.shape[1] not in (2, 3):
        raise MeshError(f"{str(path)!r}: points have shape {points.shape}, expected (n, 2|3)")
    if points.shape[1] == 3:
        z = points[:, 2]
        if np.any(z != 0):
            i = int(np.argmax(np.abs(z)))
            raise MeshError(f"{str(path)!r} is not planar: node {i} has z = {z[i]!r}")
        points = points[:, :2]
    blocks = [np.asarray(c.data) for c in m.cells if c.type == "triangle"]
    if not blocks:
        types = sorted({c.type for c in m.cells})
        raise MeshError(f"{str(path)!r} has no 'triangle' cells (found {types})")
    tri = np.vstack(blocks).astype(np.int64)
    return TriMesh(points, orient_ccw(points, tri))


def write_mesh(mesh, path):
    """Write a TriMesh with meshio (format from the file extension)."""
    import meshio
    meshio.write_points_cells(str(path), np.column_stack([mesh.nodes, np.zeros(mesh.n_nodes)]),
                              [("triangle", np.asarray(mesh.triangles))])
