"""fncf against Exudyn on rotor-cyclic: its own FFRF body, and the same FNCF body inside Exudyn."""
import numpy as np
import pytest

import fncf_exu.system as fs
from fncf_exu.rotor.cases import rotor_cyclic_system
from fncf_exu.bridges.exudyn import run_exudyn_ffrf, run_exudyn_fncf
from fncf_exu.rotor.mesher import PROBE_NODE
from fncf_exu.app.run import relative_rms

T_END = 0.4          # rest, spin-up and 0.1 s at 100 rpm; the full 1 s run is in the README


@pytest.mark.parametrize("n_modes", [50])
def test_fncf_matches_exudyn_ffrf(rotor50, n_modes):
    """Same kinematics x = A(X + Φ q): the two formulations differ only in their discretisation."""
    model = rotor50.truncated(n_modes)
    mbs = rotor_cyclic_system(model, "compact", damping_ratio=0.0)      # the undamped run from rest
    ours = fs.SolveDynamic(mbs, fs.time_step_settings(1e-4, T_END)).arrays()
    ref = run_exudyn_ffrf(model, mbs.drive_function, mbs.load_list, PROBE_NODE, 1e-4, T_END)
    assert np.allclose(ours["t"], ref["t"], rtol=0, atol=1e-12)
    assert relative_rms(ours["sensor_values"][:, 0], ref["probe_deflection"]) < 5e-3
    assert np.allclose(ours["mode_energy"][-1].sum(), ref["mode_energy"][-1].sum(), rtol=2e-2)


@pytest.mark.parametrize("form", ["compact", "planar"])
def test_fncf_matches_the_same_body_solved_by_exudyn(rotor50, form):
    model = rotor50.truncated(12)
    mbs = rotor_cyclic_system(model, form, damping_ratio=0.0)
    settings = fs.time_step_settings(1e-4, 0.32)
    ours = fs.SolveDynamic(mbs, settings).arrays()
    exu = run_exudyn_fncf(mbs, settings)
    assert relative_rms(ours["sensor_values"][:, 0], exu["probe_deflection"]) < 1e-4
    assert np.max(exu["constraint_residual"]) < 1e-10
