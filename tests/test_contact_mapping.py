"""Mapping contact forces onto the rotor's boundary nodes conserves force and moment exactly."""
import numpy as np
import pytest

from fncf_exu.errors import LoadError, SettingsError
from fncf_exu.coupling.dem_loads import substeps
from fncf_exu.coupling.contact_mapping import ContactMapper
from fncf_exu.rotor.mesher import rotor_mesh


@pytest.fixture(scope="module")
def mesh():
    return rotor_mesh()


def test_random_contacts_keep_resultant_and_moment(mesh, rng):
    mapper = ContactMapper(mesh.nodes, mesh.boundary_edges())
    boundary = mesh.nodes[mapper.boundary_nodes]
    for _ in range(20):
        k = rng.integers(1, 30)
        points = boundary[rng.integers(0, boundary.shape[0], k)] + 5e-4 * rng.standard_normal((k, 2))
        forces = rng.standard_normal((k, 2)) * 10.0 ** rng.uniform(-3, 3, (k, 1))
        nodes, nodal = mapper.map(points, forces)
        assert set(nodes) <= set(mapper.boundary_nodes)
        total = forces.sum(axis=0)
        moment = np.sum(points[:, 0] * forces[:, 1] - points[:, 1] * forces[:, 0])
        X = mesh.nodes[nodes]
        assert np.linalg.norm(nodal.sum(axis=0) - total) <= 1e-12 * np.abs(forces).sum()
        assert abs(np.sum(X[:, 0] * nodal[:, 1] - X[:, 1] * nodal[:, 0]) - moment) <= \
            1e-12 * np.sum(np.linalg.norm(points, axis=1) * np.linalg.norm(forces, axis=1))


def test_a_contact_on_an_edge_splits_by_the_edge_shape_functions(mesh):
    mapper = ContactMapper(mesh.nodes, mesh.boundary_edges())
    i, j = mesh.boundary_edges()[5]
    point = 0.3 * mesh.nodes[i] + 0.7 * mesh.nodes[j]
    nodes, nodal = mapper.map(point[None], np.array([[1.0, -2.0]]))
    force_on = dict(zip(nodes.tolist(), nodal))
    assert np.allclose(force_on[i], 0.3 * np.array([1.0, -2.0])) and np.allclose(force_on[j], 0.7 * np.array([1.0, -2.0]))


def test_bad_contacts_and_steps():
    mapper = ContactMapper(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]), [(0, 1), (1, 2), (2, 0)])
    with pytest.raises(LoadError, match="not finite"):
        mapper.map(np.array([[0.1, 0.0]]), np.array([[np.nan, 0.0]]))
    with pytest.raises(SettingsError, match="dt=0.00015 must be a whole multiple of dem_dt=0.0001"):
        substeps(1.5e-4, 1e-4)
    with pytest.raises(SettingsError, match="dem_dt must be finite and > 0, got -1.0"):
        substeps(1e-4, -1.0)
    assert substeps(4e-4, 1e-4) == 4
