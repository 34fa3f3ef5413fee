"""Rotor mesh (SPEC §1), mesh validation and meshio input."""
import numpy as np
import pytest

from fncf_exu.errors import MeshError
from fncf_exu.rotor.mesher import PROBE_NODE, RotorGeometry, paddle_frame, paddle_leading_edge_nodes, rotor_mesh
from fncf_exu.fem.mesh import TriMesh, check_mesh, orient_ccw, read_mesh


@pytest.fixture(scope="module")
def rotor():
    return rotor_mesh()


def _unit_square():
    nodes = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    return nodes, np.array([[0, 1, 2], [0, 2, 3]])


# --------------------------------------------------------------------------- rotor

def test_rotor_counts_match_paper(rotor):
    assert rotor.n_nodes == 848
    assert rotor.n_triangles == 1560
    assert rotor.boundary_nodes().size == 136
    # Euler for a domain with one hole: T = 2 I + B
    interior = rotor.n_nodes - rotor.boundary_nodes().size
    assert rotor.n_triangles == 2 * interior + rotor.boundary_nodes().size


def test_rotor_triangles_ccw_and_area_matches_outline(rotor):
    areas = rotor.triangle_areas()
    assert np.all(areas > 0)
    g = RotorGeometry()
    # independent area: annulus + four strips outside the hub (circular segment removed)
    r, hw = g.hub_radius, g.paddle_width / 2
    inside = r ** 2 * np.arcsin(hw / r) + hw * np.sqrt(r ** 2 - hw ** 2)
    exact = np.pi * (r ** 2 - g.bore_radius ** 2) + 4 * (g.paddle_width * g.paddle_radius - inside)
    # polygonal chords on the hub arcs and the bore lose a little area
    assert rotor.area == pytest.approx(exact, rel=5e-3)


def test_rotor_boundary_nodes_lie_on_outline(rotor):
    g = RotorGeometry()
    b = rotor.nodes[rotor.boundary_nodes()]
    assert np.abs(g.signed_distance(b)).max() < 1e-12
    inner = np.setdiff1d(np.arange(rotor.n_nodes), rotor.boundary_nodes())
    assert g.signed_distance(rotor.nodes[inner]).max() < 0


def test_probe_node_is_leading_outer_corner_of_45_degree_paddle(rotor):
    assert PROBE_NODE == 430
    a = np.radians(45.0)
    e_r = np.array([np.cos(a), np.sin(a)])
    e_t = np.array([-np.sin(a), np.cos(a)])     # CCW rotation: +e_t is the leading side
    corner = 0.125 * e_r + 0.006 * e_t
    assert np.linalg.norm(rotor.nodes[430] - corner) < 1e-12
    assert 430 in rotor.boundary_nodes()
    # the corner is a convex 90° vertex of the outline: its boundary edges are
    # along the tip (-e_t) and along the leading side (-e_r)
    edges = [e for e in rotor.boundary_edges() if 430 in e]
    assert len(edges) == 2
    dirs = sorted(tuple(np.round((rotor.nodes[j] - rotor.nodes[i])
                                 / np.linalg.norm(rotor.nodes[j] - rotor.nodes[i]), 9))
                  for i, j in edges)
    assert np.allclose(sorted([tuple(np.round(-e_r, 9)), tuple(np.round(e_t, 9))]), dirs)


def test_all_paddle_tip_corners_are_nodes(rotor):
    g = RotorGeometry()
    for k in range(4):
        e_r, e_t = paddle_frame(g, k)
        for sign in (-1, 1):
            corner = g.paddle_radius * e_r + sign * g.paddle_width / 2 * e_t
            assert np.linalg.norm(rotor.nodes - corner, axis=1).min() < 1e-12


def test_rotor_quality(rotor):
    # measured: min angle 16.2°, mean edge 3.5 mm; the paper's counts force boundary
    # spacing (~7.5 mm) coarser than the interior, so the boundary fans limit the angle
    min_angle = rotor.min_angle_deg()
    print(f"rotor min angle {min_angle:.2f} deg, mean edge {rotor.edge_length_mean() * 1e3:.2f} mm")
    assert min_angle > 12.0
    assert rotor.angles_deg().max() < 150.0


def test_rotor_deterministic(rotor):
    rotor_mesh.cache_clear()
    again = rotor_mesh()
    assert np.array_equal(again.nodes, rotor.nodes)
    assert np.array_equal(again.triangles, rotor.triangles)


def test_rotor_other_counts():
    g = RotorGeometry(paddle_angles_deg=(0.0, 120.0, 240.0), paddle_radius=0.1)
    m = rotor_mesh(g, n_nodes=500, n_boundary=100)
    assert m.n_nodes == 500 and m.boundary_nodes().size == 100
    assert m.n_triangles == 2 * 400 + 100
    corner = g.paddle_radius * np.array([1.0, 0.0]) + g.paddle_width / 2 * np.array([0.0, 1.0])
    assert np.linalg.norm(m.nodes[430] - corner) < 1e-12


def test_leading_edge_nodes(rotor):
    g = RotorGeometry()
    length = g.paddle_radius - g.hub_radius
    for k in range(4):
        e_r, e_t = paddle_frame(g, k)
        nodes = paddle_leading_edge_nodes(rotor, g, k)
        assert nodes.size >= 2
        s, t = rotor.nodes[nodes] @ e_r, rotor.nodes[nodes] @ e_t
        assert np.allclose(t, g.paddle_width / 2, atol=1e-12)
        assert np.all(s >= g.paddle_radius - 0.25 * length - 1e-12)
        assert np.isclose(s.max(), g.paddle_radius)          # tip corner included
        # every boundary node in that stretch is picked
        b = rotor.boundary_nodes()
        sb, tb = rotor.nodes[b] @ e_r, rotor.nodes[b] @ e_t
        expect = b[(np.abs(tb - g.paddle_width / 2) < 1e-9)
                   & (sb >= g.paddle_radius - 0.25 * length)]
        assert set(expect) == set(nodes)
    assert 430 in paddle_leading_edge_nodes(rotor, g, 0)


@pytest.mark.parametrize("kwargs, word", [
    (dict(hub_radius=-0.03), "hub_radius"),
    (dict(bore_radius=0.04), "0.04"),
    (dict(paddle_width=0.07), "0.07"),
    (dict(paddle_radius=0.02), "0.02"),
    (dict(paddle_angles_deg=(0.0, 5.0)), "5.0"),
])
def test_bad_geometry(kwargs, word):
    with pytest.raises(MeshError, match=word):
        RotorGeometry(**kwargs)


def test_paddle_index_out_of_range():
    with pytest.raises(MeshError, match="7"):
        paddle_frame(RotorGeometry(), 7)


# --------------------------------------------------------------------------- validation

def test_valid_square():
    m = TriMesh(*_unit_square())
    assert m.area == pytest.approx(1.0)
    assert len(m.boundary_edges()) == 4
    assert list(m.boundary_nodes()) == [0, 1, 2, 3]
    assert m.edge_length_mean() == pytest.approx((4 + np.sqrt(2)) / 5)
    # outer boundary CCW: signed area from the boundary edges is positive
    e = np.array(m.boundary_edges())
    p = m.nodes
    assert 0.5 * np.sum(p[e[:, 0], 0] * p[e[:, 1], 1] - p[e[:, 1], 0] * p[e[:, 0], 1]) > 0


def test_inverted_triangle_named():
    nodes, tri = _unit_square()
    tri[1] = [0, 3, 2]
    with pytest.raises(MeshError, match=r"triangle 1 .*inverted"):
        TriMesh(nodes, tri)


def test_degenerate_triangle_named():
    nodes = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [2.0, 0.0]])
    tri = np.array([[0, 1, 2], [0, 2, 3], [0, 4, 1]])     # 0, 1, 4 collinear
    with pytest.raises(MeshError, match=r"triangle 2 .*degenerate"):
        TriMesh(nodes, tri)


def test_repeated_index_is_degenerate():
    nodes, tri = _unit_square()
    tri[0] = [0, 1, 1]
    with pytest.raises(MeshError, match=r"triangle 0 .*degenerate"):
        check_mesh(nodes, tri)


def test_duplicate_nodes_named():
    nodes = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [1.0, 1.0]])
    tri = np.array([[0, 1, 2], [0, 4, 3]])
    with pytest.raises(MeshError, match=r"nodes 2 and 4"):
        TriMesh(nodes, tri)


def test_unused_node_named():
    nodes, tri = _unit_square()
    nodes = np.vstack([nodes, [[0.5, 0.5]]])
    with pytest.raises(MeshError, match=r"node 4 .*not used"):
        TriMesh(nodes, tri)


def test_disconnected_mesh_named():
    nodes, tri = _unit_square()
    nodes = np.vstack([nodes, nodes + [3.0, 0.0]])
    tri = np.vstack([tri, tri + 4])
    with pytest.raises(MeshError, match=r"2 components"):
        TriMesh(nodes, tri)


def test_vertex_only_contact_is_disconnected():
    nodes = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    tri = np.array([[0, 1, 2], [0, 3, 4]])               # bow-tie: a hinge, not a body
    with pytest.raises(MeshError, match=r"2 components"):
        TriMesh(nodes, tri)


def test_index_out_of_range_named():
    nodes, tri = _unit_square()
    tri[1, 2] = 9
    with pytest.raises(MeshError, match=r"triangle 1 .*9"):
        TriMesh(nodes, tri)


def test_non_finite_node_named():
    nodes, tri = _unit_square()
    nodes[2, 1] = np.nan
    with pytest.raises(MeshError, match=r"node 2"):
        TriMesh(nodes, tri)


def test_orient_ccw_flips_clockwise():
    nodes, tri = _unit_square()
    tri[1] = [0, 3, 2]
    fixed = orient_ccw(nodes, tri)
    assert np.all(TriMesh(nodes, fixed).triangle_areas() > 0)


# --------------------------------------------------------------------------- meshio

@pytest.mark.parametrize("suffix", [".vtu", ".msh"])
def test_meshio_round_trip(tmp_path, rotor, suffix):
    import meshio
    path = tmp_path / f"rotor{suffix}"
    # write half the triangles clockwise with a zero z column, as 3D tools do
    tri = rotor.triangles.copy()
    tri[::2] = tri[::2][:, [0, 2, 1]]
    points = np.column_stack([rotor.nodes, np.zeros(rotor.n_nodes)])
    meshio.write_points_cells(str(path), points, [("triangle", tri)])
    back = read_mesh(path)
    assert np.allclose(back.nodes, rotor.nodes, rtol=0, atol=1e-15)
    assert np.all(back.triangle_areas() > 0)
    assert {frozenset(t) for t in back.triangles} == {frozenset(t) for t in rotor.triangles}


def test_read_mesh_rejects_non_planar(tmp_path):
    import meshio
    nodes, tri = _unit_square()
    points = np.column_stack([nodes, [0.0, 0.0, 0.25, 0.0]])
    path = tmp_path / "bent.vtu"
    meshio.write_points_cells(str(path), points, [("triangle", tri)])
    with pytest.raises(MeshError, match=r"node 2 .*0.25"):
        read_mesh(path)


def test_read_mesh_rejects_no_triangles(tmp_path):
    import meshio
    nodes, _ = _unit_square()
    path = tmp_path / "lines.vtu"
    meshio.write_points_cells(str(path), np.column_stack([nodes, np.zeros(4)]),
                              [("line", np.array([[0, 1], [1, 2]]))])
    with pytest.raises(MeshError, match=r"no 'triangle' cells.*line"):
        read_mesh(path)


def test_read_mesh_unused_node_is_error(tmp_path):
    import meshio
    nodes, tri = _unit_square()
    nodes = np.vstack([nodes, [[0.5, 2.0]]])
    path = tmp_path / "extra.vtu"
    meshio.write_points_cells(str(path), np.column_stack([nodes, np.zeros(5)]),
                              [("triangle", tri)])
    with pytest.raises(MeshError, match=r"node 4"):
        read_mesh(path)
