"""3D linear tetrahedron meshes: validation, meshio input/output, a box and an extrusion of a 2D mesh."""
from dataclasses import dataclass, field

import numpy as np

from fncf_exu.errors import MeshError

# Local faces of a tetrahedron, each oriented outward for a positively oriented tet.
_TET_FACES = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])


@dataclass(frozen=True, eq=False)
class TetMesh:
    """Linear tetrahedra, positively oriented (flipped on construction). Validated on construction."""
    nodes: np.ndarray       # (n, 3) float
    tets: np.ndarray        # (t, 4) int
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        nodes = np.array(self.nodes, dtype=float, copy=True)
        tets = np.asarray(self.tets)
        if tets.size and not np.issubdtype(tets.dtype, np.integer):
            if not np.all(np.isfinite(tets)) or np.any(tets != np.round(tets)):
                raise MeshError("tetrahedron indices must be integers")
        tets = np.array(tets, dtype=np.int64, copy=True)
        _check_shapes(nodes, tets)
        vol = _signed_volumes(nodes, tets)
        tets[vol < 0] = tets[vol < 0][:, [0, 2, 1, 3]]
        nodes.setflags(write=False)
        tets.setflags(write=False)
        object.__setattr__(self, "nodes", nodes)
        object.__setattr__(self, "tets", tets)
        check_tet_mesh(nodes, tets)

    @property
    def n_nodes(self):
        return self.nodes.shape[0]

    @property
    def n_tets(self):
        return self.tets.shape[0]

    @property
    def volume(self):
        return float(_signed_volumes(self.nodes, self.tets).sum())

    def surface_triangles(self):
        """(f, 3) boundary faces, oriented outward (for drawing and surface loads)."""
        if "surface" not in self._cache:
            self._cache["surface"] = surface_triangles(self.tets)
        return self._cache["surface"]

    def nodes_where(self, predicate):
        """Sorted indices of the nodes whose coordinates satisfy ``predicate(x, y, z)``."""
        x, y, z = self.nodes.T
        return np.flatnonzero(predicate(x, y, z))


def _signed_volumes(nodes, tets):
    p = nodes[tets]
    return np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0]) / 6.0


def _check_shapes(nodes, tets):
    if nodes.ndim != 2 or nodes.shape[1] != 3 or nodes.shape[0] < 4:
        raise MeshError(f"nodes must have shape (n >= 4, 3), got {nodes.shape}")
    if tets.ndim != 2 or tets.shape[1] != 4 or tets.shape[0] < 1:
        raise MeshError(f"tets must have shape (t >= 1, 4), got {tets.shape}")
    bad = np.flatnonzero(~np.all(np.isfinite(nodes), axis=1))
    if bad.size:
        raise MeshError(f"node {bad[0]} has non-finite coordinates {nodes[bad[0]].tolist()}")
    out = np.flatnonzero(np.any((tets < 0) | (tets >= nodes.shape[0]), axis=1))
    if out.size:
        raise MeshError(f"tetrahedron {out[0]} has node indices {tets[out[0]].tolist()} "
                        f"outside [0, {nodes.shape[0]})")


def surface_triangles(tets):
    """Faces used by exactly one tetrahedron, outward for positively oriented tets."""
    faces = np.asarray(tets)[:, _TET_FACES].reshape(-1, 3)
    key = np.sort(faces, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return faces[counts[inverse.ravel()] == 1]


def check_tet_mesh(nodes, tets, degenerate_rtol=1e-8, duplicate_rtol=1e-12):
    """Raise MeshError unless the tetrahedron mesh is usable for FE (positive orientation expected)."""
    nodes = np.asarray(nodes, dtype=float)
    tets = np.asarray(tets, dtype=np.int64)
    _check_shapes(nodes, tets)
    s = np.sort(tets, axis=1)
    repeated = np.flatnonzero(np.any(s[:, 1:] == s[:, :-1], axis=1))
    if repeated.size:
        raise MeshError(f"tetrahedron {repeated[0]} is degenerate: repeated node in "
                        f"{tets[repeated[0]].tolist()}")
    vol = _signed_volumes(nodes, tets)
    mean = np.abs(vol).mean()
    tiny = np.flatnonzero(np.abs(vol) <= degenerate_rtol * mean)
    if tiny.size:
        raise MeshError(f"tetrahedron {tiny[0]} {tets[tiny[0]].tolist()} is degenerate: volume "
                        f"{vol[tiny[0]]:.3g} vs mean {mean:.3g}")
    inverted = np.flatnonzero(vol < 0)
    if inverted.size:
        raise MeshError(f"tetrahedron {inverted[0]} {tets[inverted[0]].tolist()} is inverted "
                        f"(volume {vol[inverted[0]]:.3g})")
    size = float(np.linalg.norm(nodes.max(axis=0) - nodes.min(axis=0)))
    from scipy.spatial import cKDTree
    pairs = cKDTree(nodes).query_pairs(duplicate_rtol * size, output_type="ndarray")
    if len(pairs):
        i, j = sorted(pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))][0])
        raise MeshError(f"nodes {i} and {j} coincide at {nodes[i].tolist()}")
    used = np.zeros(nodes.shape[0], dtype=bool)
    used[tets.ravel()] = True
    unused = np.flatnonzero(~used)
    if unused.size:
        raise MeshError(f"node {unused[0]} is not used by any tetrahedron ({unused.size} unused in total)")
    faces = np.sort(tets[:, _TET_FACES].reshape(-1, 3), axis=1)
    uniq, counts = np.unique(faces, axis=0, return_counts=True)
    over = np.flatnonzero(counts > 2)
    if over.size:
        raise MeshError(f"face {uniq[over[0]].tolist()} is shared by {counts[over[0]]} tetrahedra")
    _check_connected(tets, nodes.shape[0])


def _check_connected(tets, n):
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components
    rows = np.repeat(tets[:, 0], 3)
    cols = tets[:, 1:].ravel()
    graph = sp.coo_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))
    n_comp, labels = connected_components(graph, directed=False)
    if n_comp > 1:
        raise MeshError(f"mesh is disconnected: {n_comp} components (nodes per component "
                        f"{np.bincount(labels).tolist()})")


def box_tet_mesh(lx, ly, lz, nx, ny, nz, origin=(0.0, 0.0, 0.0)):
    """Box [0, lx]×[0, ly]×[0, lz] (+ origin) of nx·ny·nz hexahedra, six tetrahedra each
    (Kuhn split: conforming across cells)."""
    for name, value in (("nx", nx), ("ny", ny), ("nz", nz)):
        if int(value) != value or value < 1:
            raise MeshError(f"{name} must be an integer >= 1, got {value!r}")
    for name, value in (("lx", lx), ("ly", ly), ("lz", lz)):
        if not (np.isfinite(value) and value > 0):
            raise MeshError(f"{name} must be finite and > 0, got {value!r}")
    nx, ny, nz = int(nx), int(ny), int(nz)
    x, y, z = (np.linspace(0.0, L, k + 1) for L, k in ((lx, nx), (ly, ny), (lz, nz)))
    X, Y, Z = np.meshgrid(x, y, z, indexing="ij")
    nodes = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()]) + np.asarray(origin, dtype=float)

    def idx(i, j, k):
        return (i * (ny + 1) + j) * (nz + 1) + k

    i, j, k = (a.ravel() for a in np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"))
    corner = {(a, b, c): idx(i + a, j + b, k + c) for a in (0, 1) for b in (0, 1) for c in (0, 1)}
    # the six paths from (0,0,0) to (1,1,1) along the axes in every order
    tets = []
    for order in ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)):
        p = [0, 0, 0]
        verts = [corner[tuple(p)]]
        for axis in order:
            p[axis] = 1
            verts.append(corner[tuple(p)])
        tets.append(np.column_stack(verts))
    return TetMesh(nodes, np.vstack(tets))


def extrude(mesh2d, thickness, layers, centred=True):
    """Tetrahedra of a 2D triangle mesh extruded through ``thickness`` in ``layers`` layers.

    Node p of layer l is ``l * n + p`` (layer 0 first), so the 2D node numbering repeats per layer.
    Each prism is split into three tetrahedra by the global-index rule (conforming across prisms).
    """
    if int(layers) != layers or layers < 1:
        raise MeshError(f"layers must be an integer >= 1, got {layers!r}")
    if not (np.isfinite(thickness) and thickness > 0):
        raise MeshError(f"thickness must be finite and > 0, got {thickness!r}")
    layers = int(layers)
    xy, tri = np.asarray(mesh2d.nodes, dtype=float), np.asarray(mesh2d.triangles, dtype=np.int64)
    n = xy.shape[0]
    z = np.linspace(0.0, thickness, layers + 1) - (0.5 * thickness if centred else 0.0)
    nodes = np.vstack([np.column_stack([xy, np.full(n, zl)]) for zl in z])
    a, b, c = np.sort(tri, axis=1).T          # a < b < c: each quad's diagonal starts at its lower node
    tets = []
    for layer in range(layers):
        lo, hi = layer * n, (layer + 1) * n
        A, B, C, A1, B1, C1 = a + lo, b + lo, c + lo, a + hi, b + hi, c + hi
        tets += [np.column_stack(t) for t in ((A, B, C, C1), (A, B, B1, C1), (A, A1, B1, C1))]
    return TetMesh(nodes, np.vstack(tets))


def read_tet_mesh(path):
    """Read any meshio-readable mesh with 'tetra' cells (other cell types are ignored)."""
    import meshio
    try:
        m = meshio.read(path)
    except (Exception, SystemExit) as exc:  # meshio raises many types (and exits on bad XML)
        raise MeshError(f"cannot read mesh file {str(path)!r}: {exc}") from exc
    points = np.asarray(m.points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise MeshError(f"{str(path)!r}: points have shape {points.shape}, expected (n, 3)")
    blocks = [np.asarray(c.data) for c in m.cells if c.type == "tetra"]
    if not blocks:
        raise MeshError(f"{str(path)!r} has no 'tetra' cells (found {sorted({c.type for c in m.cells})})")
    tets = np.vstack(blocks).astype(np.int64)
    used = np.unique(tets)
    if used.size < points.shape[0]:        # files often carry geometry points no cell uses
        remap = np.full(points.shape[0], -1, dtype=np.int64)
        remap[used] = np.arange(used.size)
        points, tets = points[used], remap[tets]
    return TetMesh(points, tets)


def write_tet_mesh(mesh, path):
    """Write a TetMesh with meshio (format from the file extension)."""
    import meshio
    meshio.write_points_cells(str(path), np.asarray(mesh.nodes), [("tetra", np.asarray(mesh.tets))])
