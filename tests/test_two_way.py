"""Two-way DEM coupling (SPEC §13): the modal body, the energy books, the single-sphere impact and the trap."""
import json

import numpy as np
import pytest

from fncf_exu.app.cli import main
from fncf_exu.coupling.modal_structure import ModalStructure
from fncf_exu.errors import SettingsError
from fncf_exu.fem.modal import free_free_modes
from fncf_exu.rotor.drive import RotorDrive
from fncf_exu.rotor.impact import HeldDrive, impact_measures, sphere_impact
from fncf_exu.rotor.mesher import RotorGeometry, rotor_mesh

G, H = 9.81, 0.05


@pytest.fixture(scope="module")
def stiff(rotor50):
    """The rotor with E × 1e4 (the rigid limit), same mesh and modes count."""
    from fncf_exu.fem.modal import Material
    m = rotor50.material
    return free_free_modes(rotor_mesh(RotorGeometry()), Material(m.E * 1e4, m.nu, m.rho, m.thickness), n_modes=50)


@pytest.fixture(scope="module")
def impacts(rotor50):
    return {c: sphere_impact(rotor50, c) for c in ("rigid", "one-way", "two-way")}


def _impact_energy(drum):
    return drum.mass * G * H


# ---------------------------------------------------------------- the modal body


def test_propagator_is_exact_free_vibration(rotor10):
    """One mode started at q = 1, ζ = 0.05: the analytic damped oscillation after 300 steps, to round-off."""
    s = ModalStructure(rotor10, HeldDrive(), 1e-4, damping_ratio=0.05)
    s.q = np.eye(s.m)[0].copy()
    for _ in range(300):
        s.advance()
    w, z, t = s.omega[0], 0.05, 300 * 1e-4
    wd = w * np.sqrt(1 - z * z)
    exact = np.exp(-z * w * t) * (np.cos(wd * t) + z * w / wd * np.sin(wd * t))
    assert s.q[0] == pytest.approx(exact, abs=1e-12)
    # the exact propagator books all the lost energy as damping
    assert s.damping_dissipation == pytest.approx(0.5 * w * w - s.energy(), rel=1e-10)


def test_drive_work_of_a_rigid_spin_up_is_the_rotational_energy(rotor10):
    """No contacts, undamped: the drive work from the angular-momentum balance equals T + V at the end."""
    s = ModalStructure(rotor10, RotorDrive(), 1e-4)
    s.t = 0.19
    for _ in range(1500):
        s.advance()
    assert s.drive_work == pytest.approx(s.energy(), rel=1e-6)
    assert s.energy() == pytest.approx(0.5 * s.J0 * RotorDrive().omega_max ** 2, rel=1e-3)


# ---------------------------------------------------------------- sphere-impact


def test_rigid_books_close_and_match_the_restitution(impacts):
    drum, s, _ = impacts["rigid"]
    m = impact_measures(s)
    assert m["effective_restitution"] == pytest.approx(0.5, abs=1e-3)
    books = drum.books.summary(_impact_energy(drum))
    # the contact dissipates (1 − e²) of the kinetic energy it meets (pymunk adds g·dt before the impulse)
    v = m["impact_velocity_m_s"] + G * drum.dt
    assert books["dem_dissipation_j"] == pytest.approx(0.75 * 0.5 * drum.mass * v * v, rel=1e-3)
    assert abs(books["residual_rel"]) < 1e-4


def test_two_way_impact_energy_residual_within_one_percent(impacts):
    drum, s, _ = impacts["two-way"]
    books = drum.books.summary(_impact_energy(drum))
    assert abs(books["residual_rel"]) <= 0.01
    assert books["damping_dissipation_j"] > 0.1 * _impact_energy(drum)   # the paddle really rang
    m = impact_measures(s)
    assert 0.55 < m["effective_restitution"] < 0.8                       # SPEC §13 prototype: 0.685
    assert 0.5e-3 < m["tip_deflection_max_m"] < 1.2e-3                    # prototype: 0.77 mm


def test_one_way_replay_creates_energy_the_trap(impacts):
    """A kinematic rotor returns the rigid rebound while the structure also takes the impulse."""
    drum, s, _ = impacts["one-way"]
    books = drum.books.summary(_impact_energy(drum))
    assert books["residual_rel"] < -1.0
    assert impact_measures(s)["effective_restitution"] == pytest.approx(0.5, abs=1e-3)


@pytest.mark.parametrize("coupling", ["one-way", "two-way"])
def test_structure_receives_minus_the_spheres_rotor_impulse_every_step(impacts, coupling):
    drum, s, _ = impacts[coupling]
    scale = np.max(np.abs(s["sphere_rotor_impulse"]))
    assert scale > 1e-3
    assert np.max(np.abs(s["structure_impulse"] + s["sphere_rotor_impulse"])) <= 1e-12 * scale
    # and the sphere's own momentum change says the same (its only contact is the rotor)
    assert np.max(np.abs(s["sphere_momentum_change"] - s["sphere_rotor_impulse"])) <= 1e-12 * scale


def test_rigid_limit_two_way_reproduces_rigid(stiff, impacts):
    drum, s, _ = sphere_impact(stiff, "two-way")
    rigid = impacts["rigid"][1]
    assert impact_measures(s)["effective_restitution"] == pytest.approx(0.5, rel=0.01)
    y, y_ref = s["sphere_position"][:, 1], rigid["sphere_position"][:, 1]
    assert np.sqrt(np.mean((y - y_ref) ** 2)) / np.ptp(y_ref) < 0.01
    assert abs(drum.books.summary(_impact_energy(drum))["residual_rel"]) < 1e-3


def test_rigid_limit_drum_settles_as_one_way_within_pymunks_own_error(stiff):
    """The settling drum (0.1 s, the rotor at rest) in the rigid limit, two-way against one-way on the same FNCF
    body: every step the same number of rotor contacts, and sphere positions closer than pymunk's own iteration
    error (one-way at 50 against 200 iterations). A proxy whose velocity was set g·dt low, for pymunk to add g·dt,
    gave every resting contact a bounce of e·g·dt: the contacts chattered (3 to 9 of 9 a step) and the positions
    differed by 0.114 mm against a floor of 0.072 mm."""
    from fncf_exu.coupling.fncf_structure import FNCFStructure
    from fncf_exu.rotor.drum import DrumSettings, initial_sphere_positions
    from fncf_exu.rotor.two_way import CoupledDrum
    settings, geometry = DrumSettings(), RotorGeometry()
    start = initial_sphere_positions(settings, geometry)
    runs = {}
    for coupling, iterations in (("one-way", 50), ("one-way", 200), ("two-way", 50)):
        structure = FNCFStructure(stiff, RotorDrive(), settings.dem_dt, 0.02, t_end=0.1)
        d = CoupledDrum(settings, structure, rotor_mesh(geometry), geometry, start, coupling, iterations=iterations)
        counts = []
        d.run(0.1, callback=lambda dd: counts.append(len(dd.last["impulses"])))
        runs[coupling, iterations] = (np.array(counts), d.sphere_states()[0])
    (n1, x1), (_, x200), (n2, x2) = runs["one-way", 50], runs["one-way", 200], runs["two-way", 50]
    assert n1[300:].min() > 0 and np.array_equal(n2[300:], n1[300:])
    floor = np.sqrt(np.mean(np.sum((x200 - x1) ** 2, axis=1)))
    assert floor > 1e-5
    assert np.sqrt(np.mean(np.sum((x2 - x1) ** 2, axis=1))) < 0.5 * floor


def test_cli_sphere_impact_writes_the_audit(tmp_path):
    out = tmp_path / "imp"
    assert main(["run", "sphere-impact", "--modes", "10", "--t-end", "0.12", "--no-rerun", "--out", str(out),
                 "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    audit = summary["energy_audit"]
    for key in ("drive_work_j", "delta_sphere_kinetic_j", "delta_sphere_potential_j", "delta_structure_kinetic_j",
                "delta_structure_strain_j", "dem_dissipation_j", "damping_dissipation_j", "residual_j"):
        assert key in audit
    assert set(summary["comparison"]) == {"rigid", "one-way", "two-way"}
    assert (out / "energy.png").exists() and (out / "impact.png").exists()


def test_bad_coupling_is_rejected(tmp_path):
    from fncf_exu.app.run import RunOptions
    with pytest.raises(SettingsError, match="coupling"):
        RunOptions(scenario="sphere-impact", coupling="sideways").validate()
    with pytest.raises(SettingsError, match="--coupling does nothing here"):
        RunOptions(scenario="rotor-cyclic", coupling="two-way").validate()
    with pytest.raises(SystemExit) as exc:
        main(["run", "sphere-impact", "--coupling", "sideways", "--out", str(tmp_path)])
    assert exc.value.code == 2
