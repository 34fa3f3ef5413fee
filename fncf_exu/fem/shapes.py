"""Structured meshes of simple shapes, and node sets on them (for markers, joints, sensors)."""
import numpy as np

from fncf_exu.errors import MeshError
from fncf_exu.fem.mesh import TriMesh

_PATTERNS = ("alternate", "right", "left")


def rectangle_mesh(length, height, nx, ny, origin=(0.0, 0.0), pattern="alternate"):
    """P1 triangles on [ox, ox + length] × [oy, oy + height], nx × ny cells, 2 triangles a cell.

    Node (i, j), i along x (0..nx), j along y (0..ny), has index j·(nx + 1) + i.
    ``pattern``: diagonal of each cell; "alternate" flips it in a checkerboard, so the mesh is
    symmetric about the mid-lines when nx and ny are even (bending modes without a skew bias);
    "right" is the / diagonal everywhere, "left" the \\ diagonal.
    """
    for name, value in (("length", length), ("height", height)):
        if not (np.isfinite(value) and value > 0):
            raise MeshError(f"rectangle {name} must be finite and > 0, got {value!r}")
    for name, value in (("nx", nx), ("ny", ny)):
        if int(value) != value or value < 1:
            raise MeshError(f"rectangle {name} must be an integer >= 1, got {value!r}")
    if pattern not in _PATTERNS:
        raise MeshError(f"pattern must be one of {_PATTERNS}, got {pattern!r}")
    ox, oy = (float(c) for c in origin)
    if not (np.isfinite(ox) and np.isfinite(oy)):
        raise MeshError(f"origin must be finite, got {origin!r}")
    nx, ny = int(nx), int(ny)
    x = ox + np.linspace(0.0, length, nx + 1)
    y = oy + np.linspace(0.0, height, ny + 1)
    X, Y = np.meshgrid(x, y)                      # (ny+1, nx+1): row j, column i
    nodes = np.column_stack([X.ravel(), Y.ravel()])
    i, j = np.meshgrid(np.arange(nx), np.arange(ny))
    i, j = i.ravel(), j.ravel()
    a = j * (nx + 1) + i                          # lower left, then CCW: b, c, d
    b, c, d = a + 1, a + nx + 2, a + nx + 1
    if pattern == "right":
        flip = np.zeros(a.size, dtype=bool)
    elif pattern == "left":
        flip = np.ones(a.size, dtype=bool)
    else:
        flip = (i + j) % 2 == 1
    t1 = np.where(flip[:, None], np.column_stack([a, b, d]), np.column_stack([a, b, c]))
    t2 = np.where(flip[:, None], np.column_stack([b, c, d]), np.column_stack([a, c, d]))
    tri = np.empty((2 * a.size, 3), dtype=np.int64)
    tri[0::2], tri[1::2] = t1, t2
    return TriMesh(nodes, tri)


def _nodes_of(mesh):
    return np.asarray(mesh.nodes, dtype=float)


def _tolerance(nodes, tol):
    if tol is not None:
        return float(tol)
    return 1e-9 * float(np.linalg.norm(nodes.max(axis=0) - nodes.min(axis=0)))


def nodes_on_line(mesh, point, direction, tol=None):
    """Sorted indices of the nodes within ``tol`` of the infinite line through ``point`` along
    ``direction``, ordered along ``direction``. Raises MeshError if there are none."""
    nodes = _nodes_of(mesh)
    p = np.asarray(point, dtype=float)
    d = np.asarray(direction, dtype=float)
    if p.shape != (2,) or d.shape != (2,) or not np.all(np.isfinite(p)) or not np.all(np.isfinite(d)):
        raise MeshError(f"point and direction must be finite 2-vectors, got {point!r}, {direction!r}")
    norm = np.linalg.norm(d)
    if norm == 0:
        raise MeshError(f"direction must be non-zero, got {direction!r}")
    d = d / norm
    rel = nodes - p
    dist = np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0])
    found = np.flatnonzero(dist <= _tolerance(nodes, tol))
    if not found.size:
        raise MeshError(f"no mesh node on the line through {p.tolist()} along {d.tolist()} "
                        f"(closest at distance {dist.min():.3g})")
    return found[np.argsort(rel[found] @ d, kind="stable")]


def edge_nodes(mesh, x=None, y=None, tol=None):
    """Nodes on the line x = ``x`` (ordered by y) or y = ``y`` (ordered by x); give exactly one."""
    if (x is None) == (y is None):
        raise MeshError(f"give exactly one of x, y; got x={x!r}, y={y!r}")
    if x is not None:
        return nodes_on_line(mesh, (x, 0.0), (0.0, 1.0), tol)
    return nodes_on_line(mesh, (0.0, y), (1.0, 0.0), tol)


def nearest_node(mesh, point, tol=None):
    """Index of the node nearest ``point``; with ``tol``, MeshError unless it lies within tol."""
    nodes = _nodes_of(mesh)
    p = np.asarray(point, dtype=float)
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise MeshError(f"point must be a finite 2-vector, got {point!r}")
    dist = np.linalg.norm(nodes - p, axis=1)
    k = int(np.argmin(dist))
    if tol is not None and dist[k] > tol:
        raise MeshError(f"no mesh node within {tol!r} of {p.tolist()} (nearest: node {k} at "
                        f"{nodes[k].tolist()}, distance {dist[k]:.3g})")
    return k


def uniform_weights(node_set):
    """Weights 1/n for a node set (``MarkerSuperElementPosition`` semantics: Σ w = 1)."""
    n = len(node_set)
    if n < 1:
        raise MeshError("node set is empty")
    return np.full(n, 1.0 / n)
