"""rotor-drum with two-way coupling (SPEC §13): determinism, impulse balance, the books on the full drum."""
import numpy as np
import pytest

from fncf_exu.coupling.fncf_structure import FNCFStructure
from fncf_exu.rotor.drive import RotorDrive
from fncf_exu.rotor.drum import DrumSettings, initial_sphere_positions
from fncf_exu.rotor.mesher import RotorGeometry, rotor_mesh
from fncf_exu.rotor.two_way import CoupledDrum


def _drum(model, coupling="two-way", seed=0, drive=None, t_end=1.0):
    settings, geometry = DrumSettings(seed=seed), RotorGeometry()
    structure = FNCFStructure(model, drive or RotorDrive(), settings.dem_dt, 0.02, t_end=t_end)
    return CoupledDrum(settings, structure, rotor_mesh(geometry), geometry,
                       initial_sphere_positions(settings, geometry), coupling)


@pytest.fixture(scope="module")
def stiff10(rotor10):
    from fncf_exu.fem.modal import Material, free_free_modes
    m = rotor10.material
    return free_free_modes(rotor_mesh(RotorGeometry()), Material(m.E * 1e4, m.nu, m.rho, m.thickness), n_modes=10)


def test_two_way_drum_is_deterministic_and_seed_dependent(rotor50):
    runs = []
    for seed in (0, 0, 1):
        d = _drum(rotor50, seed=seed)
        d.run(0.02)
        runs.append((d.sphere_states()[0], d.structure.q.copy()))
    assert np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1])
    assert not np.array_equal(runs[0][0], runs[2][0])


def test_structure_receives_the_rotor_impulses_every_step(rotor50):
    d = _drum(rotor50)
    seen = 0
    for _ in range(100):
        points, impulses = d.step()
        if len(impulses):
            seen += 1
            total = impulses.sum(axis=0)
            assert np.allclose(d.last_structure_impulse, total, rtol=0, atol=1e-12 * np.abs(impulses).max())
    assert seen > 20            # the check ran (the pile rests on the paddles)


@pytest.mark.parametrize("coupling", ["rigid", "two-way"])
def test_spinning_drum_books_close_rigid_and_in_the_rigid_limit(rotor10, stiff10, coupling):
    """A kinematic rotor, and two-way with E × 1e4, spun up at once: the drive work, the sphere energies and the
    contact dissipation balance to pymunk's floor."""
    d = _drum(rotor10 if coupling == "rigid" else stiff10, coupling, drive=RotorDrive(t_start=0.0, t_full=0.02))
    d.run(0.04)
    books = d.books.summary()
    assert books["drive_work_j"] > 0.1
    assert abs(books["residual_j"]) < 1e-3 * books["drive_work_j"]


@pytest.mark.slow
def test_two_way_drum_one_second_residual_within_two_percent_of_the_drive_work(rotor50):
    d = _drum(rotor50)
    d.run(1.0)
    books = d.books.summary()
    assert abs(books["residual_j"]) <= 0.02 * books["drive_work_j"]


def test_cli_two_way_drum_writes_audit_scene_and_recording(tmp_path):
    import json
    from fncf_exu.app.cli import main
    from fncf_exu.app.recording import read_series
    out = tmp_path / "drum"
    assert main(["run", "rotor-drum", "--coupling", "two-way", "--modes", "10", "--t-end", "0.02", "--out", str(out),
                 "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["coupling"] == "two-way" and "residual_j" in summary["energy_audit"]
    for f in ("scene.png", "energy.png", "deflection.png", "recording.rrd"):
        assert (out / f).exists()
    series = read_series(out / "recording.rrd")
    t, residual = series["energy_audit/residual_j"]
    assert t[-1] == pytest.approx(0.02) and np.all(np.isfinite(residual))
    # books in the recording = books in the summary
    assert residual[-1] == pytest.approx(summary["energy_audit"]["residual_j"], rel=1e-12, abs=1e-15)


def test_two_way_rejects_what_it_cannot_do(tmp_path):
    from fncf_exu.app.run import RunOptions
    from fncf_exu.errors import SettingsError
    for bad, name in ((dict(solver="exudyn-ffrf"), "--solver exudyn-ffrf"),
                      (dict(checkpoint_every=0.01), "--checkpoint-every 0.01")):
        for coupling in ("two-way", None):            # two-way is rotor-drum's default
            with pytest.raises(SettingsError, match=f"{name} does not work with --coupling two-way"):
                RunOptions(scenario="rotor-drum", coupling=coupling, **bad).validate()
    RunOptions(scenario="rotor-drum", basis="variable").validate()     # the FNCF body takes a variable basis
    with pytest.raises(SettingsError, match="rigid"):
        RunOptions(scenario="rotor-drum", coupling="rigid").validate()


@pytest.mark.slow
def test_without_neighbour_correction_the_residual_is_the_missed_cross_terms(rotor50):
    """Separate proxies miss how one contact moves another: the energy they create is the cross terms of the
    low modes' jumps (SPEC §13's untested case), measured here to 10 % over settling and the first spin-up."""
    d = _drum(rotor50)
    d.neighbour_correction = False
    d.run(0.3)
    books = d.books.summary()
    assert books["residual_j"] < 0
    assert -books["residual_j"] == pytest.approx(d.cross_term_energy, rel=0.1)


def test_two_way_sub_cycles_the_records(tmp_path):
    """dt = 2 dem-dt: the DEM and the modal body still step every 1e-4 s; outputs every 2e-4 s."""
    from fncf_exu.app.run import RunOptions, run
    arrays, summary = run(RunOptions(scenario="rotor-drum", coupling="two-way", modes=10, dt=2e-4, dem_dt=1e-4,
                                     t_end=0.01, rerun=False, progress=False))
    assert arrays["t"].size == 50 and arrays["t"][0] == pytest.approx(2e-4)
    assert summary["energy_audit"]["drive_work_j"] == pytest.approx(0.0, abs=1e-12)     # rotor at rest until 0.2 s


def test_cli_two_way_drum_with_a_variable_basis_over_the_integrated_modes(tmp_path):
    """The basis spans the modes the FNCF body integrates (ω·dt ≤ 1), not --modes: its mean active count is
    reported from the run and is at most that many."""
    import json
    from fncf_exu.app.cli import main
    out = tmp_path / "var"
    assert main(["run", "rotor-drum", "--basis", "variable", "--modes", "10", "--t-end", "0.02", "--no-rerun",
                 "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert 0 < summary["mean_active_modes"] <= summary["low_modes"] < summary["modes"]


def test_a_basis_of_the_wrong_size_is_refused(rotor10):
    from fncf_exu.errors import SettingsError
    from fncf_exu.solvers.basis import VariableBasis
    with pytest.raises(SettingsError, match="the basis has 10 modes; the integrated body has"):
        FNCFStructure(rotor10, RotorDrive(), 1e-4, 0.02, t_end=0.01, basis=VariableBasis(10, threshold_rel=1e-3))
