"""The rotor cases through the multibody core reproduce the landed single-body code (commit in the data file)
to 1e-10 relative RMS in the probe deflection: undamped, fixed and variable basis, rotor-cyclic 1 s and
rotor-drum 0.4 s (seed 0; the contact history is stored with the data so every machine replays the same loads).
Data: tools/make_regression_data.py."""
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


@pytest.mark.parametrize("name", ["cyclic_fixed", "cyclic_variable", "drum_fixed", "drum_variable"])
def test_rotor_cases_reproduce_landed_code(rotor50, name):
    scenario, basis = name.split("_")
    mbs = rotor_cyclic_system(rotor50) if scenario == "cyclic" else rotor_drum_system(rotor50, _history())
    t_end = 1.0 if scenario == "cyclic" else float(DATA["drum_t"][-1])
    settings = time_step_settings(1e-4, round(t_end, 10))
    result = SolveDynamic(mbs, settings,
                          basis=VariableBasis(50, threshold_rel=DEFAULT_THRESHOLD_REL) if basis == "variable" else None)
    probe = result.arrays()["sensor_values"][:, 0, :][EVERY - 1::EVERY]
    ref = DATA[name]
    assert probe.shape == ref.shape
    err = np.sqrt(np.mean(np.sum((probe - ref) ** 2, axis=1))) / np.max(np.linalg.norm(ref, axis=1))
    assert err <= 1e-10, f"{name}: relative RMS {err:.3e} against the landed code"
