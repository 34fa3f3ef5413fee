"""The compiled Newton loop (numba) solves the same equations as the numpy reference loop."""
import numpy as np
import pytest

import fncf_exu.system as fs
from fncf_exu.rotor.cases import rotor_cyclic_system
from fncf_exu.app.run import relative_rms


@pytest.mark.parametrize("form", ["compact", "planar", "3d"])
def test_engines_agree(rotor10, form):
    runs = {}
    for engine in ("numpy", "numba"):
        settings = fs.time_step_settings(1e-4, 0.32)
        settings.engine = engine
        result = fs.SolveDynamic(rotor_cyclic_system(rotor10, form), settings)
        runs[engine] = result
    a, b = runs["numpy"].arrays(), runs["numba"].arrays()
    assert relative_rms(b["sensor_values"][:, 0], a["sensor_values"][:, 0]) < 1e-9
    assert np.max(b["constraint_residual"]) < 1e-12
    assert np.allclose(a["constraint_residual"], b["constraint_residual"], atol=1e-14)
    # one factorisation serves the whole spin-up: the frame-rotation reuse works in both (the compiled loop's
    # matrix of the co-rotational driven frame also follows the drive's rate: the landed driven step shows the reuse)
    settings = fs.time_step_settings(1e-4, 0.32)
    settings.timeIntegration.generalizedAlpha.corotationalDrive = False
    landed = fs.SolveDynamic(rotor_cyclic_system(rotor10, form), settings)
    assert landed.info["factorizations"] == runs["numpy"].info["factorizations"] == 1


def test_unknown_engine(rotor10):
    settings = fs.time_step_settings(1e-4, 0.001)
    settings.engine = "fortran"
    with pytest.raises(fs.SettingsError, match="unknown engine 'fortran'"):
        fs.SolveDynamic(rotor_cyclic_system(rotor10, "compact"), settings)
