"""The rotor cases through the multibody core reproduce the landed single-body code (commit in the data file)
to 1e-10 relative RMS in the probe deflection: undamped, fixed and variable basis, rotor-cyclic 1 s and
rotor-drum 0.4 s (seed 0; the contact history is stored with the data so every machine replays the same loads),
with the landed scheme (no velocity/acceleration projection); with the projection of SPEC §10 (the default) the
fixed-basis runs move by at most 1e-6. The co-rotational driven frame (generalizedAlpha.corotationalDrive) would
move rotor-cyclic by 3.6e-3 (a different second-order discretisation of the rotation, tests/test_corotational.py);
by default it starts at |θ̇|h ≥ 1.5e-3, above rotor-cyclic's 1.05e-3, and the explicit lines here switch it off. Data: tools/make_regression_data.py."""
from pathlib import Path

import numpy as np
import pytest

from fncf_exu.coupling.dem_loads import ContactHistory
from fncf_exu.rotor.cases import rotor_cyclic_system, rotor_drum_system
from fncf_exu.solvers.basis import DEFAULT_THRESHOLD_REL, VariableBasis
from fncf_exu.system import SolveDynamic, time_step_settings

DATA = np.load(Path(__file__).parent / "data" / "regression_rotor.npz")
EVERY = 4


def _history():
    t, nodes, forces = DATA["drum_t"], DATA["drum_nodes"], DATA["drum_nodal_forces"]
    z = np.zeros((t.size, 2))
    return ContactHistory(t=t, force=z, moment=z[:, 0], n_contacts=z[:, 0], nodes=nodes, nodal_forces=forces,
                          force_body=z)


CASES = [(name, False, 1e-10) for name in ("cyclic_fixed", "cyclic_variable", "drum_fixed", "drum_variable")] + \
    [(name, True, 1e-6) for name in ("cyclic_fixed", "drum_fixed")]   # a variable basis switches modes at
#   thresholds, so a 1e-6 change can move a switch by a step: its projected runs are checked against the fixed basis


@pytest.mark.parametrize("name, project, tolerance", CASES)
def test_rotor_cases_reproduce_landed_code(rotor50, name, project, tolerance):
    scenario, basis = name.split("_")
    mbs = rotor_cyclic_system(rotor50) if scenario == "cyclic" else rotor_drum_system(rotor50, _history())
    t_end = 1.0 if scenario == "cyclic" else float(DATA["drum_t"][-1])
    settings = time_step_settings(1e-4, round(t_end, 10))
    settings.timeIntegration.generalizedAlpha.projectVelocityAcceleration = project
    settings.timeIntegration.generalizedAlpha.corotationalDrive = False
    result = SolveDynamic(mbs, settings,
                          basis=VariableBasis(50, threshold_rel=DEFAULT_THRESHOLD_REL) if basis == "variable" else None)
    probe = result.arrays()["sensor_values"][:, 0, :][EVERY - 1::EVERY]
    ref = DATA[name]
    assert probe.shape == ref.shape
    err = np.sqrt(np.mean(np.sum((probe - ref) ** 2, axis=1))) / np.max(np.linalg.norm(ref, axis=1))
    assert err <= tolerance, f"{name}: relative RMS {err:.3e} against the landed code"


def test_default_rotor_cyclic_within_1e_6_of_landed(rotor50):
    """Issue 10's "nothing else moves": the default settings, as they are, against the landed code."""
    settings = time_step_settings(1e-4, 1.0)
    result = SolveDynamic(rotor_cyclic_system(rotor50), settings)
    probe = result.arrays()["sensor_values"][:, 0, :][EVERY - 1::EVERY]
    ref = DATA["cyclic_fixed"]
    err = np.sqrt(np.mean(np.sum((probe - ref) ** 2, axis=1))) / np.max(np.linalg.norm(ref, axis=1))
    print(f"\ndefault rotor-cyclic: relative RMS {err:.3e} against the landed code")
    assert err <= 1e-6
