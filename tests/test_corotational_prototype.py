"""The co-rotational generalized-α prototype (tools/corotational_spin.py, SPEC §10 free spin): the Newmark/α
relations applied in a frame turning at the body's own spin W make a pure spin a fixed point, so a free FNCF
rotor keeps ω at ρ∞ < 1 where the landed scheme loses it to numerical damping; second order is kept."""
import runpy
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def corot():
    return runpy.run_path(str(ROOT / "tools" / "corotational_spin.py"))


def test_free_spin_keeps_omega_where_the_landed_scheme_loses_it(corot, rotor10):
    """1000 rpm, ρ∞ 0.5, dt 1e-4, 10 modes, 0.01 s from the steady deflection (ω constant in the exact solution)."""
    landed, _ = corot["free_spin"](rotor10, 1000, 0.5, 1e-4, 0.01, corotational=False)
    loss, st = corot["free_spin"](rotor10, 1000, 0.5, 1e-4, 0.01, corotational=True)
    print(f"\nloss of ω: landed {landed:.3e}, co-rotational {loss:.3e}")
    assert landed > 1e-6                 # the defect is there to be fixed (6.1e-6, mostly the start-up transient)
    assert abs(loss) <= 1e-11
    assert st.constraint_residual <= 1e-12


def test_corotational_scheme_is_second_order(corot, rotor10):
    """A free rotor that spins at 3000 rpm and vibrates (ω varies): errors in q(t_end) against each scheme's own
    run at h/16 fall at order 2 ± 0.3, and the two fine runs agree to the landed scheme's own error there."""
    model = rotor10.truncated(1)
    hs = (2e-4, 1e-4, 5e-5)
    out = corot["convergence"](model, rpm=3000, rho_inf=0.9, t_end=0.01, hs=hs, h_ref=1.25e-5)
    for cor, (errs, _) in out.items():
        orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
        print(f"\n{'co-rotational' if cor else 'landed'}: errors {errs}, orders {orders}")
        assert np.all(np.abs(orders - 2) <= 0.3), orders
    errs_landed = out[False][0]
    ref_gap = np.max(np.abs(out[True][1] - out[False][1])) / np.max(np.abs(out[False][1]))
    landed_ref_error = errs_landed[-1] / 16          # second order from h 5e-5 to 1.25e-5 (ratio 4)
    assert ref_gap <= 2 * landed_ref_error, (ref_gap, landed_ref_error)
    assert out[True][0][-1] < 0.1 * errs_landed[-1]  # the frame's numerical damping was the dominant error
