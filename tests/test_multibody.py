"""The multibody core against independent references: a rigid double pendulum against its minimal-coordinate
ODE (DOP853), the flexible pendulum and slider-crank against Exudyn's own FFRF body built from the same modes,
the slider against the rigid slider-crank closed form, energy conservation, constraints, and bad input."""
import numpy as np
import pytest

from fncf_exu import system as fs
from fncf_exu.bridges.exudyn_multibody import run_pendulum_flexible_ffrf, run_slider_crank_flexible_ffrf
from fncf_exu.errors import LoadError, SettingsError
from fncf_exu.items.joint_revolute_2d import RevoluteJoint2D
from fncf_exu.items.load_mass_proportional import LoadMassProportional
from fncf_exu.items.markers import MarkerBodyPosition, MarkerSuperElementPosition
from fncf_exu.items.sensors import SensorEnergy, SensorMarker
from fncf_exu.multibody_scenarios import (PendulumFlexible, SliderCrankFlexible, pendulum_flexible_system,
                                          slider_crank_flexible_system)
from references import DoublePendulum, slider_crank_position


def rel_rms(x, ref):
    return float(np.sqrt(np.mean(np.sum((x - ref) ** 2, axis=1))) / np.max(np.linalg.norm(ref, axis=1)))


def settings(dt, t_end, rho=1.0):
    s = fs.time_step_settings(dt, t_end)
    s.timeIntegration.generalizedAlpha.spectralRadius = rho
    return s


def stored(mbs, name):
    return mbs.GetSensorStoredData(mbs.sensors[mbs.sensor_names[name]])


# ---- rigid bodies -------------------------------------------------------------------------------------------
def double_pendulum(m=(1.0, 0.6), l=(0.5, 0.3)):
    mbs = fs.MainSystem()
    ground = mbs.AddObject(fs.ObjectGround())
    bars = [mbs.AddObject(fs.ObjectRigidBody2D(physicsMass=mi, physicsInertia=mi * li ** 2 / 12,
                                               referencePosition=(x0, 0.0), physicsCenterOfMass=(0.5 * li, 0.0)))
            for mi, li, x0 in ((m[0], l[0], 0.0), (m[1], l[1], l[0]))]
    g0 = mbs.AddMarker(MarkerBodyPosition(ground, (0.0, 0.0)))
    a0 = mbs.AddMarker(MarkerBodyPosition(bars[0], (0.0, 0.0)))
    a1 = mbs.AddMarker(MarkerBodyPosition(bars[0], (l[0], 0.0)))
    b0 = mbs.AddMarker(MarkerBodyPosition(bars[1], (0.0, 0.0)))
    tip = mbs.AddMarker(MarkerBodyPosition(bars[1], (l[1], 0.0)))
    mbs.AddObject(RevoluteJoint2D((g0, a0)))
    mbs.AddObject(RevoluteJoint2D((a1, b0)))
    for b in bars:
        mbs.AddLoad(LoadMassProportional(b, (0.0, -9.81)))
    sensors = (mbs.AddSensor(SensorMarker(tip, "Position")), mbs.AddSensor(SensorEnergy("total")))
    return mbs, sensors


def test_rigid_double_pendulum_matches_minimal_coordinates():
    mbs, (tip, energy) = double_pendulum()
    t_end, dt = 1.0, 1e-4
    result = fs.SolveDynamic(mbs, settings(dt, t_end, 0.9))
    ours = mbs.GetSensorStoredData(mbs.sensors[tip])
    ref = DoublePendulum(1.0, 0.5, 0.6, 0.3)
    exact = ref.points(ref.solve(ours[:, 0]))["tip"]
    err = rel_rms(ours[:, 1:], exact)
    assert err <= 1e-4, err
    assert np.nanmax(result.constraint_residual) <= 1e-10
    # halving the step divides the error by about four (second order); at newton.relativeTolerance 1e-10
    # the per-step Newton residue (~1e-6 over 10⁴ steps) would hide the discretisation error at dt 1e-4
    errs = []
    for h in (2 * dt, dt):
        mbs2, (tip2, _) = double_pendulum()
        s = settings(h, t_end, 1.0)
        s.timeIntegration.newton.relativeTolerance = 1e-12
        fs.SolveDynamic(mbs2, s)
        data = mbs2.GetSensorStoredData(mbs2.sensors[tip2])
        errs.append(rel_rms(data[:, 1:], ref.points(ref.solve(data[:, 0]))["tip"]))
    assert 2 ** 1.7 < errs[0] / errs[1] < 2 ** 2.3, errs       # observed order 2 ± 0.3
    E = mbs.GetSensorStoredData(mbs.sensors[energy])[:, 1]
    swing = 9.81 * (1.0 * 0.25 + 0.6 * (0.5 + 0.15))           # potential energy of the released pose
    assert np.ptp(E) <= 1e-4 * swing


@pytest.mark.parametrize("project", [False, True])
def test_initial_angular_velocity_of_a_rigid_body_is_a_free_spin(project):
    """A free rigid body in natural coordinates spins at its initial rate. With the projection (SPEC §10) this needs
    the stale modified-Newton matrix (no frame reuse) to converge until its estimated remaining error is 1e-3 of
    the tolerance (kernels.STALE_REMAINING): the velocity gets γ/(βh) = 2e4 times any position error left."""
    mbs = fs.MainSystem()
    w = 7.0
    body = mbs.AddObject(fs.ObjectRigidBody2D(physicsMass=2.0, physicsInertia=0.3, initialAngularVelocity=w))
    m = mbs.AddMarker(MarkerBodyPosition(body, (0.2, 0.0)))
    s = mbs.AddSensor(SensorMarker(m, "Position"))
    run = settings(1e-4, 0.5, 1.0)
    run.timeIntegration.generalizedAlpha.projectVelocityAcceleration = project
    fs.SolveDynamic(mbs, run)
    data = mbs.GetSensorStoredData(mbs.sensors[s])
    exact = 0.2 * np.column_stack([np.cos(w * data[:, 0]), np.sin(w * data[:, 0])])
    assert rel_rms(data[:, 1:], exact) <= 1e-6


# ---- flexible pendulum ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def pendulum():
    scenario = PendulumFlexible()
    return scenario, scenario.beam.model()


def test_pendulum_flexible_matches_exudyn_ffrf_and_conserves_energy(pendulum):
    scenario, model = pendulum
    t_end = 0.5
    errors = []
    for dt in (2e-4, 1e-4):
        mbs = pendulum_flexible_system(model, scenario)
        result = fs.SolveDynamic(mbs, settings(dt, t_end, 1.0))
        ffrf = run_pendulum_flexible_ffrf(model, scenario, dt, t_end, spectral_radius=1.0)
        tip, pos = stored(mbs, "tip_deflection"), stored(mbs, "tip_position")
        errors.append((rel_rms(tip[:, 1:], ffrf["tip_deflection"]), rel_rms(pos[:, 1:], ffrf["tip_position"])))
        assert np.nanmax(result.constraint_residual) <= 1e-10
    (d_coarse, p_coarse), (d_fine, p_fine) = errors
    assert d_fine <= 5e-3 and p_fine <= 5e-3, errors
    assert d_fine < d_coarse, errors                       # the two discretisations converge together
    energy = stored(mbs, "energy")[:, 1]
    assert np.ptp(energy - energy[0]) <= 1e-4 * ffrf["released_potential_energy"]
    reaction = stored(mbs, "hinge_reaction")[:, 1:]
    assert rel_rms(reaction, -ffrf["hinge_reaction"]) <= 1e-2     # Exudyn reports the force on the ground


# ---- flexible slider-crank -----------------------------------------------------------------------------------
def test_slider_crank_flexible_matches_exudyn_ffrf_and_the_rigid_closed_form():
    scenario = SliderCrankFlexible()
    model = scenario.rod.model()
    t_end, dt = 0.25, 1e-4
    mbs = slider_crank_flexible_system(model, scenario)
    result = fs.SolveDynamic(mbs, settings(dt, t_end, 0.9))
    ffrf = run_slider_crank_flexible_ffrf(model, scenario, dt, t_end, spectral_radius=0.9)
    mid = stored(mbs, "mid_span_deflection")
    assert rel_rms(mid[:, 1:], ffrf["mid_span_deflection"]) <= 1e-2
    slider = stored(mbs, "slider_position")
    theta = np.array([scenario.drive.angle(t) for t in slider[:, 0]])
    closed = slider_crank_position(theta, scenario.crank_length, scenario.rod.length)
    assert np.max(np.abs(slider[:, 1] - closed)) <= 1e-3 * scenario.crank_length
    assert np.max(np.abs(slider[:, 2])) <= 1e-12
    assert np.nanmax(result.constraint_residual) <= 1e-10


# ---- bad input -----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def beam():
    return PendulumFlexible().beam.model()


def test_joint_on_markers_of_the_same_body(beam):
    mbs = fs.MainSystem()
    b = mbs.AddObject(fs.ObjectFNCF(beam))
    m0 = mbs.AddMarker(MarkerBodyPosition(b, (0.0, 0.0)))
    m1 = mbs.AddMarker(MarkerBodyPosition(b, (0.1, 0.0)))
    mbs.AddObject(RevoluteJoint2D((m0, m1)))
    with pytest.raises(SettingsError, match="same body 0"):
        mbs.Assemble()


def test_marker_node_outside_the_mesh(beam):
    mbs = fs.MainSystem()
    b = mbs.AddObject(fs.ObjectFNCF(beam))
    g = mbs.AddObject(fs.ObjectGround())
    m0 = mbs.AddMarker(MarkerSuperElementPosition(b, [0, beam.n_nodes + 3]))
    m1 = mbs.AddMarker(MarkerBodyPosition(g))
    mbs.AddObject(RevoluteJoint2D((m1, m0)))
    with pytest.raises(SettingsError, match=f"node {beam.n_nodes + 3} is not in the mesh"):
        mbs.Assemble()


def test_weights_that_do_not_sum_to_one(beam):
    mbs = fs.MainSystem()
    b = mbs.AddObject(fs.ObjectFNCF(beam))
    g = mbs.AddObject(fs.ObjectGround())
    m0 = mbs.AddMarker(MarkerSuperElementPosition(b, [0, 1], [0.5, 0.6]))
    mbs.AddObject(RevoluteJoint2D((mbs.AddMarker(MarkerBodyPosition(g)), m0)))
    with pytest.raises(SettingsError, match="sum to 1, got 1.1"):
        mbs.Assemble()


def test_second_drive_on_one_rotation(beam):
    mbs = fs.MainSystem()
    b = mbs.AddObject(fs.ObjectFNCF(beam))
    from fncf_exu.rotor.drive import RotorDrive
    mbs.AddObject(fs.PinnedReference(b))
    mbs.AddObject(fs.PrescribedRotation(RotorDrive(), b))
    mbs.AddObject(fs.PrescribedRotation(RotorDrive(), b))
    with pytest.raises(SettingsError, match="two drives"):
        mbs.Assemble()


def test_overconstrained_system_names_the_redundant_rows():
    mbs = fs.MainSystem()
    g = mbs.AddObject(fs.ObjectGround())
    p = mbs.AddObject(fs.ObjectMassPoint2D(physicsMass=1.0, referencePosition=(1.0, 0.0)))
    mg = mbs.AddMarker(MarkerBodyPosition(g, (1.0, 0.0)))
    mp = mbs.AddMarker(MarkerBodyPosition(p))
    mbs.AddObject(RevoluteJoint2D((mg, mp)))
    mbs.AddObject(RevoluteJoint2D((mg, mp)))
    with pytest.raises(SettingsError, match=r"rows \[2, 3\] are redundant"):
        mbs.Assemble()


def test_item_referencing_an_unknown_body(beam):
    mbs = fs.MainSystem()
    mbs.AddObject(fs.ObjectFNCF(beam))
    mbs.AddMarker(MarkerBodyPosition(7, (0.0, 0.0)))
    mbs.AddLoad(LoadMassProportional(0))
    mbs.AddSensor(SensorMarker(0))
    with pytest.raises(SettingsError, match="body 7"):
        mbs.Assemble()


def test_body_without_mass():
    with pytest.raises(SettingsError, match="physicsMass must be finite and > 0, got 0"):
        mbs = fs.MainSystem()
        mbs.AddObject(fs.ObjectMassPoint2D(physicsMass=0.0))
        mbs.Assemble()
    mbs = fs.MainSystem()
    mbs.AddObject(fs.ObjectGround())
    with pytest.raises(SettingsError, match="no body with mass"):
        mbs.Assemble()


def test_gravity_on_ground_is_an_error():
    mbs = fs.MainSystem()
    g = mbs.AddObject(fs.ObjectGround())
    mbs.AddObject(fs.ObjectMassPoint2D(physicsMass=1.0))
    mbs.AddLoad(LoadMassProportional(g))
    with pytest.raises(LoadError, match="has no mass"):
        mbs.Assemble()


def test_adding_an_item_after_a_solve_invalidates_the_cached_problem():
    mbs = fs.MainSystem()
    p = mbs.AddObject(fs.ObjectMassPoint2D(physicsMass=2.0))
    s = mbs.AddSensor(SensorMarker(mbs.AddMarker(MarkerBodyPosition(p)), "Position"))
    fs.SolveDynamic(mbs, settings(1e-3, 0.1))
    assert np.allclose(mbs.GetSensorStoredData(mbs.sensors[s])[:, 1:], 0.0)
    mbs.AddLoad(LoadMassProportional(p, (0.0, -9.81)))
    fs.SolveDynamic(mbs, settings(1e-3, 0.1))
    y = mbs.GetSensorStoredData(mbs.sensors[s])[-1, 2]
    assert y == pytest.approx(-0.5 * 9.81 * 0.1 ** 2, rel=1e-9)


# ---- the command line and the scenario scripts ----------------------------------------------------------------
def test_cli_runs_both_solvers_and_writes_every_output(tmp_path):
    import json
    from fncf_exu.app.cli import main
    for solver in ("fncf", "exudyn-ffrf"):
        out = tmp_path / solver
        assert main(["run", "pendulum-flexible", "--solver", solver, "--t-end", "0.05", "--out", str(out),
                     "--quiet"]) == 0
        for name in ("result.npz", "summary.json", "deflection.png", "recording.rrd"):
            assert (out / name).exists(), name
    a, b = (np.load(tmp_path / s / "result.npz") for s in ("fncf", "exudyn-ffrf"))
    assert set(a.files) == set(b.files) and "sensor_tip_deflection" in a.files
    assert rel_rms(a["sensor_tip_deflection"], b["sensor_tip_deflection"]) <= 1e-3
    assert rel_rms(a["sensor_hinge_reaction"], b["sensor_hinge_reaction"]) <= 1e-2    # same sign convention
    summary = json.loads((tmp_path / "fncf" / "summary.json").read_text())
    assert summary["scenario"] == "pendulum-flexible" and summary["max_constraint_residual"] <= 1e-10


def test_cli_rejects_rotor_options_on_multibody_scenarios(tmp_path, capsys):
    from fncf_exu.app.cli import main
    assert main(["run", "slider-crank-flexible", "--modes", "5", "--out", str(tmp_path)]) == 2
    assert "--modes" in capsys.readouterr().err


@pytest.mark.parametrize("script", ["pendulum_flexible.py", "slider_crank_flexible.py"])
def test_scenario_scripts_run_and_report_physics(script, capsys):
    import runpy
    from pathlib import Path
    module = runpy.run_path(str(Path(__file__).parents[1] / "scenarios" / script))
    mbs, result = module["main"](["--t-end", "0.1"])
    assert np.nanmax(result.constraint_residual) <= 1e-10
    assert "max constraint residual" in capsys.readouterr().out


def test_initial_state_that_violates_a_joint_is_an_error():
    mbs = fs.MainSystem()
    g = mbs.AddObject(fs.ObjectGround())
    p = mbs.AddObject(fs.ObjectMassPoint2D(physicsMass=1.0, referencePosition=(1.0, 0.0)))
    mbs.AddObject(RevoluteJoint2D((mbs.AddMarker(MarkerBodyPosition(g, (0.0, 0.0))), mbs.AddMarker(MarkerBodyPosition(p)))))
    with pytest.raises(SettingsError, match=r"violates constraint rows \[0\] by up to 1 .*RevoluteJoint2D 2"):
        fs.SolveDynamic(mbs, settings(1e-3, 0.01))
