"""The two-way drum's numba kernels against the numpy / scipy / LAPACK code they replace (SPEC §13)."""
import numpy as np
import pytest

from fncf_exu.coupling.contact_mapping import ContactMapper
from fncf_exu.coupling.modal_structure import ModalStructure
from fncf_exu.rotor import two_way_kernels as K
from fncf_exu.rotor.impact import HeldDrive
from fncf_exu.rotor.mesher import RotorGeometry, rotor_mesh


@pytest.fixture(scope="module")
def mesh():
    return rotor_mesh(RotorGeometry())


def test_eig2_is_lapacks_2x2_eigh_with_its_eigenvector_signs():
    """The proxy's lever arm follows the stiffest direction's eigenvector: its sign must be numpy's (dsyevd)."""
    rng = np.random.default_rng(3)
    a = rng.normal(size=(4000, 2, 2))
    a = a + a.transpose(0, 2, 1)
    a[:1000] = np.einsum("kij,klj->kil", a[:1000], a[:1000])          # positive semi-definite, as mobilities
    a[1000:1200, 0, 1] = a[1000:1200, 1, 0] = 1e-30                     # nearly diagonal: LAPACK's split
    a[1200:1300, 1, 1] = a[1200:1300, 0, 0]                             # equal diagonal
    lam, vec = np.linalg.eigh(a)
    got = np.array([K.eig2(m[0, 0], m[1, 0], m[1, 1]) for m in a])
    scale = np.abs(lam).max(axis=1)
    assert np.max(np.abs(got[:, :2] - lam) / scale[:, None]) < 1e-15
    assert np.max(np.abs(got[:, 2:] - vec[:, :, 0])) < 1e-14          # same vector, same sign


def test_nearest_edge_is_the_mappers_projection(mesh):
    mapper = ContactMapper(mesh.nodes, mesh.boundary_edges())
    rng = np.random.default_rng(4)
    r = rng.uniform(0.0, 0.12, 3000)
    phi = rng.uniform(0, 2 * np.pi, 3000)
    p = np.column_stack([r * np.cos(phi), r * np.sin(phi)])
    edge, s, _ = mapper.project(p)
    mid = np.ascontiguousarray(mapper.a + 0.5 * mapper.e)
    got = [K.nearest_edge(x, y, mapper.a, mapper.e, mapper.e2, mid, mapper._candidates) for x, y in p]
    assert np.array_equal([g[0] for g in got], edge)
    assert np.array_equal([g[1] for g in got], s)


def test_nearest_edge_on_the_grid_is_the_full_scan(mesh):
    """The binned search returns the full scan's edge and s bit for bit: points near and far from the rotor, on
    the midpoints (distance ties between edges), on the bins' lines, outside the bins."""
    mapper = ContactMapper(mesh.nodes, mesh.boundary_edges())
    mid = np.ascontiguousarray(mapper.a + 0.5 * mapper.e)
    grid = K.edge_grid(mid)
    rng = np.random.default_rng(7)
    r = rng.uniform(0.0, 0.3, 4000)
    phi = rng.uniform(0, 2 * np.pi, 4000)
    x0, y0, h = grid[2][:3]
    lines = np.column_stack([x0 + h * rng.integers(0, 13, 500), rng.uniform(-0.12, 0.12, 500)])
    p = np.vstack([np.column_stack([r * np.cos(phi), r * np.sin(phi)]), mid, mapper.a, 0.5 * (mid[:-1] + mid[1:]),
                   lines, lines[:, ::-1], [[5.0, -3.0], [0.0, 0.0]]])
    checked = 0
    for x, y in p:
        ref = K.nearest_edge(x, y, mapper.a, mapper.e, mapper.e2, mid, mapper._candidates)
        got = K.nearest_edge_grid(x, y, mapper.a, mapper.e, mapper.e2, mid, mapper._candidates, grid)
        assert got == ref
        checked += 1
    assert checked == len(p) and grid[1].size == len(mid)
    assert K.nearest_edge_grid(0.01, 0.02, mapper.a, mapper.e, mapper.e2, mid, mapper._candidates, K.NO_GRID) == \
        K.nearest_edge(0.01, 0.02, mapper.a, mapper.e, mapper.e2, mid, mapper._candidates)


def test_couple_conserves_force_and_moment_and_is_the_mapped_modal_impulse(mesh, rotor10):
    """Φᵀ j of the nodal impulses (ContactMapper.map, then ModalStructure.modal_impulse) and the received impulse
    (= the sum of the contact impulses) at a rotated rotor."""
    s = ModalStructure(rotor10, HeldDrive(0.7), 1e-4)
    mapper = ContactMapper(mesh.nodes, mesh.boundary_edges())
    rng = np.random.default_rng(5)
    theta = 0.7
    c, sn = np.cos(theta), np.sin(theta)
    R = np.array([[c, -sn], [sn, c]])
    body = mapper.a[rng.integers(0, len(mapper.a), 7)] + rng.normal(scale=2e-4, size=(7, 2))
    points = body @ R.T
    impulses = rng.normal(scale=1e-3, size=(7, 2))
    nodes, nodal = mapper.map(points @ R, impulses @ R)
    reference = s.modal_impulse(nodes, nodal)
    modal = np.empty(s.m)
    modes_n = np.ascontiguousarray(np.transpose(s.modes3, (1, 0, 2)))
    moment, jx, jy, cross = K.couple(points, impulses, c, sn, mapper.a, mapper.e, mapper.e2,
                                     np.ascontiguousarray(mapper.a + 0.5 * mapper.e), mapper._candidates, mapper.i,
                                     mapper.j, modes_n, np.ascontiguousarray(s.low), modal)
    assert np.allclose(modal, reference, rtol=0, atol=1e-14 * np.abs(reference).max())
    assert np.allclose([jx, jy], impulses.sum(axis=0), rtol=0, atol=1e-15)
    assert moment == pytest.approx(np.sum(points[:, 0] * impulses[:, 1] - points[:, 1] * impulses[:, 0]), rel=1e-13)
    # cross terms: ½(|Σ a|² − Σ|a|²) over the low modes of the per-contact jumps a
    per = np.einsum("mkc,kc->km", s.modes3[:, nodes, :], nodal)
    a = (per[:7] + per[7:])[:, s.low]
    assert cross == pytest.approx(0.5 * (a.sum(axis=0) @ a.sum(axis=0) - np.sum(a * a)), rel=1e-10)


def test_contacts_sum_arbiters_in_lexsort_order_whatever_pymunks_hash_order():
    """The same arbiters listed in two orders give bitwise the same books (determinism across runs)."""
    rng = np.random.default_rng(6)
    n_b, n_a = 6, 9
    ids = np.array([50, 10, 40, 20, 60, 30], dtype=np.int64)
    fb = rng.normal(size=(n_b, 5))
    ai = np.column_stack([ids[rng.integers(0, 3, n_a)], ids[3 + rng.integers(0, 3, n_a)],
                          rng.integers(1, 3, n_a)]).astype(np.int64)
    af = rng.normal(size=(n_a, 10))
    af[:3, :2] = 0.0                                                     # ties in the first keys
    order = np.argsort(ids)
    sphere_row = np.array([3, 4, 5], dtype=np.int64)
    vel, omega = rng.normal(size=(3, 2)), rng.normal(size=3)
    placed_row = np.array([0, 1], dtype=np.int64)
    placed = rng.normal(size=(2, 5))

    def run(perm):
        out = [np.empty((3, 2)), np.empty((3, 2)), np.empty(3), np.empty((n_a, 2)), np.empty((n_a, 2)),
               np.empty(n_a, dtype=np.int64)]
        res = K.contacts(ids, fb, ai[perm], af[perm], ids[order], order, sphere_row, vel, omega, 0.0, -9.81, 1e-4,
                         placed_row, placed, -1, *out)
        return res, out
    (r1, o1), (r2, o2) = run(np.arange(n_a)), run(rng.permutation(n_a))
    assert r1 == r2 and r1[0] > 0
    for x, y in zip(o1, o2):
        assert np.array_equal(x[:r1[0]] if x.shape[0] == n_a else x, y[:r1[0]] if y.shape[0] == n_a else y)


def test_arbiter_order_is_numpys_lexsort_ties_included():
    """The kernels' one-pass sort of the arbiters is np.lexsort by (point A x, y, point B x, y), ties (equal
    coordinates, ±0) kept in pymunk's order."""
    from fncf_exu.rotor.two_way_kernels import _lexsort4
    rng = np.random.default_rng(1)
    for trial in range(300):
        n = int(rng.integers(0, 40))
        af = rng.integers(0, 3, size=(n, 10)).astype(float) if trial % 2 else rng.standard_normal((n, 10))
        if trial % 5 == 0 and n:
            af[::2, 0], af[1::2, 0] = 0.0, -0.0
        ref = np.lexsort(af[:, 3::-1].T) if n else np.zeros(0, dtype=np.int64)
        assert np.array_equal(_lexsort4(af, n), ref)


def test_proxy_batch_setter_is_the_single_setters_in_their_order():
    """A proxy's angle, position, velocity, ω and force through pymunk's batch setter (one C call, the records of
    batch_records) leave the body as the single setters do (after mass, moment and cog; position depends on the
    angle and cog set before it)."""
    from types import SimpleNamespace

    import pymunk
    from pymunk._chipmunk import lib

    from fncf_exu.rotor.two_way import CoupledDrum
    from fncf_exu.rotor.two_way_kernels import batch_records
    rng = np.random.default_rng(0)
    holder = SimpleNamespace(_set_data=None)
    out = rng.standard_normal((5, 17))
    out[:, :2] = np.abs(out[:, :2]) + 0.1
    bodies = []
    for batch in (False, True):
        space = pymunk.Space()
        bs = [pymunk.Body(1.0, 1.0) for _ in range(5)]
        space.add(*bs)
        if batch:
            data, floats = CoupledDrum._setter(holder, 5)
            batch_records(out, floats)
            data.floatArray.num = 0
        for b, o in zip(bs, out.tolist()):
            cp = b._body
            lib.cpBodySetMass(cp, o[0])
            lib.cpBodySetMoment(cp, o[1])
            lib.cpBodySetCenterOfGravity(cp, (o[2], o[3]))
            if batch:
                lib.pmSpaceBodySetIteratorFuncBatched(cp, data)
            else:
                lib.cpBodySetAngle(cp, o[4])
                lib.cpBodySetPosition(cp, (o[5], o[6]))
                lib.cpBodySetVelocity(cp, (o[7], o[8]))
                lib.cpBodySetAngularVelocity(cp, o[9])
                lib.cpBodySetForce(cp, (o[15], o[16]))
        bodies.append([(b.angle, *b.position, *b.velocity, b.angular_velocity, *b.force,
                        *b.local_to_world((0.3, -0.7)), *b.velocity_at_local_point((0.2, 0.5))) for b in bs])
    assert bodies[0] == bodies[1]
    assert bodies[0][0][0] == out[0, 4] and np.allclose(bodies[0][0][1:3], out[0, 5:7], rtol=1e-12, atol=1e-15)
    assert bodies[0][0][6:8] == tuple(out[0, 15:17])


# ---- pymunk's C functions called by address from the compiled step (two_way._COMPILED_READ, _C_SETTERS) --------

def _settled_drum(model, steps=150):
    from fncf_exu.coupling.fncf_structure import FNCFStructure
    from fncf_exu.rotor.drive import RotorDrive
    from fncf_exu.rotor.drum import DrumSettings, initial_sphere_positions
    from fncf_exu.rotor.two_way import CoupledDrum
    settings, geometry = DrumSettings(), RotorGeometry()
    structure = FNCFStructure(model, RotorDrive(t_start=0.0, t_full=0.05), settings.dem_dt, 0.02, t_end=0.05)
    d = CoupledDrum(settings, structure, rotor_mesh(geometry), geometry, initial_sphere_positions(settings, geometry))
    for _ in range(steps):
        d.step()
    return d


def test_compiled_batch_read_is_pymunks_batch_api(rotor10):
    """read_batches (pymunk's iterators by address) against pymunk.batch.get_space_bodies / get_space_arbiters."""
    import pymunk.batch as batch
    from fncf_exu.rotor import two_way as T
    if not T._COMPILED_READ:
        pytest.skip("pymunk's batch arrays are not laid out as read_batches assumes: the Python read runs")
    d = _settled_drum(rotor10)
    ids, fb, ai, af = (x.copy() for x in K.read_batches(d._reader.addresses))
    bodies, arbiters = batch.Buffer(), batch.Buffer()
    batch.get_space_bodies(d.space, T._BODY_FIELDS, bodies)
    batch.get_space_arbiters(d.space, T._ARB_FIELDS, arbiters)
    ref_ids = np.frombuffer(bodies.int_buf(), dtype=np.int64)
    assert ai.shape[0] > 10                 # contacts were read
    assert np.array_equal(ids, ref_ids)
    assert np.array_equal(fb, np.frombuffer(bodies.float_buf(), dtype=float).reshape(-1, 5))
    assert np.array_equal(ai, np.frombuffer(arbiters.int_buf(), dtype=np.int64).reshape(-1, 3))
    assert np.array_equal(af, np.frombuffer(arbiters.float_buf(), dtype=float).reshape(-1, 10))


def test_compiled_proxy_setters_are_pymunks_body_properties():
    """set_proxies (pymunk's C setters by address) leaves the bodies as pymunk's properties set them."""
    import pymunk
    from fncf_exu.rotor import two_way as T
    if not T._C_SETTERS.size:
        pytest.skip("no compiled setters on this platform: the Python loop sets the proxies")
    rng = np.random.default_rng(5)
    out = rng.uniform(0.1, 2.0, (3, 17))
    spaces = []
    for compiled in (True, False):
        space = pymunk.Space()
        bodies = [pymunk.Body(1.0, 1.0) for _ in range(3)]
        space.add(*bodies)
        holder = type("Holder", (), {"_set_data": None})()        # keeps the batch record's C arrays alive
        data, floats = T.CoupledDrum._setter(holder, 3)
        K.batch_records(out, floats)
        data.floatArray.num = 0
        if compiled:
            addresses = np.array([int(T._ffi.cast("uintptr_t", b._body)) for b in bodies], dtype=np.int64)
            data_address = int(T._ffi.cast("uintptr_t", data))
            K.set_proxies(addresses, out, T._C_SETTERS, data_address)
        else:
            for b, o in zip(bodies, out):
                b.mass, b.moment, b.center_of_gravity = o[0], o[1], (o[2], o[3])
                b.angle, b.position, b.velocity, b.angular_velocity = o[4], (o[5], o[6]), (o[7], o[8]), o[9]
                b.force = (o[15], o[16])
        space.step(1e-3)                    # (the same step after the same state)
        spaces.append([(b.mass, b.moment, tuple(b.center_of_gravity), b.angle, tuple(b.position), tuple(b.velocity),
                        b.angular_velocity) for b in bodies])
    assert spaces[0] == spaces[1]


def test_two_way_step_is_the_same_with_the_python_reads_and_setters(rotor10, monkeypatch):
    """The compiled reads and setters against the Python path they replace: the same run, bit for bit."""
    from fncf_exu.rotor import two_way as T
    if not (T._COMPILED_READ and T._C_SETTERS.size):
        pytest.skip("the compiled reads or setters do not run on this platform")
    runs = []
    for compiled in (True, False):
        if not compiled:
            monkeypatch.setattr(T, "_COMPILED_READ", False)
            monkeypatch.setattr(T, "_C_SETTERS", np.zeros(0, dtype=np.int64))
        d = _settled_drum(rotor10, 300)
        runs.append((*d.sphere_states(), d.structure.q, d.structure.v, *d.books.arrays().values(),
                     d.last["impulses"], np.array([d.proxy_steps])))
    assert runs[0][-1][0] > 300             # proxies were placed
    for a, b in zip(*runs):
        assert np.array_equal(a, b)
