"""2D triangle meshes: validation and meshio input/output."""
from dataclasses import dataclass, field

import numpy as np

from fncf_exu.errors import MeshError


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


LENGTH_UNITS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}
# A body larger than this (in metres, after the unit) is more likely a mesh in mm read as m: warn.
PLAUSIBLE_EXTENT_M = 10.0


class MeshUnitsWarning(UserWarning):
    """A mesh's size suggests its coordinates are in another length unit than assumed."""


def read_mesh(path, length_unit="m"):
    """Read any meshio-readable planar triangle mesh; triangles are oriented CCW.

    Coordinates are taken in ``length_unit`` (m, cm or mm) and returned in metres. A mesh spanning more
    than PLAUSIBLE_EXTENT_M metres gets a :class:`MeshUnitsWarning` naming its extent and the unit assumed.
    """
    import contextlib
    import io
    import meshio
    if length_unit not in LENGTH_UNITS:
        raise MeshError(f"unknown length unit {length_unit!r}; choose one of {', '.join(LENGTH_UNITS)}")
    chatter = io.StringIO()
    try:
        # meshio prints its own messages and calls sys.exit() on some unreadable files
        with contextlib.redirect_stdout(chatter), contextlib.redirect_stderr(chatter):
            m = meshio.read(path)
    except (Exception, SystemExit) as exc:  # meshio raises many types; keep the cause
        said = " ".join(chatter.getvalue().split())
        detail = str(exc) if not isinstance(exc, SystemExit) or exc.code not in (None, 0, 1) else ""
        reason = "; ".join(x for x in (detail, said) if x) or type(exc).__name__
        raise MeshError(f"cannot read mesh file {str(path)!r}: {reason}") from None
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
    points = points * LENGTH_UNITS[length_unit]
    extent = np.ptp(points, axis=0) if points.size else np.zeros(2)
    if float(np.max(extent)) > PLAUSIBLE_EXTENT_M:
        import warnings
        warnings.warn(f"mesh {str(path)!r} spans {extent[0]:.4g} m × {extent[1]:.4g} m with its coordinates "
                      f"taken in {length_unit}; if they are in mm, read it with length_unit='mm' "
                      f"(fncf-exu: --length-unit mm)", MeshUnitsWarning, stacklevel=2)
    return TriMesh(points, orient_ccw(points, tri))


def write_mesh(mesh, path):
    """Write a TriMesh with meshio (format from the file extension)."""
    import meshio
    meshio.write_points_cells(str(path), np.column_stack([mesh.nodes, np.zeros(mesh.n_nodes)]),
                              [("triangle", np.asarray(mesh.triangles))])
