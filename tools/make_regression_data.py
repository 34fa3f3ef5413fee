"""Store the rotor cases' probe deflections as regression data (run once, on the code to be preserved).

Writes tests/data/regression_rotor.npz: rotor-cyclic and rotor-drum (0.4 s, seed 0), fixed and variable
basis, undamped, today's defaults otherwise; the drum's contact history is stored with it, so the test
replays the same loads on any machine.
"""
import argparse
import subprocess
from pathlib import Path

import numpy as np

from fncf_exu.rotor.model import rotor_modal_model
from fncf_exu.rotor.cases import rotor_cyclic_system, rotor_drum_system
from fncf_exu.solvers.basis import DEFAULT_THRESHOLD_REL, VariableBasis
from fncf_exu.system import SolveDynamic, time_step_settings

EVERY = 4          # keep every 4th step: enough for a 1e-10 comparison, a quarter of the size
DRUM_T_END = 0.4


def drum_history(t_end):
    from fncf_exu.app.run import RunOptions, _drum_history
    history, _ = _drum_history(RunOptions(scenario="rotor-drum", t_end=t_end, progress=False), None)
    return history


def cases(model, history):
    for scenario, t_end, make in (("cyclic", 1.0, lambda: rotor_cyclic_system(model)),
                                  ("drum", DRUM_T_END, lambda: rotor_drum_system(model, history))):
        for basis in ("fixed", "variable"):
            yield f"{scenario}_{basis}", t_end, make, basis


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--out", default="out/regression_rotor.npz",
                   help="default out/; pass tests/data/regression_rotor.npz to update the committed data")
    args = p.parse_args()
    model = rotor_modal_model(50)
    history = drum_history(DRUM_T_END)
    data = {"commit": subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip(),
            "drum_nodes": history.nodes, "drum_t": history.t, "drum_nodal_forces": history.nodal_forces.astype(np.float64)}
    for name, t_end, make, basis in cases(model, history):
        mbs = make()
        result = SolveDynamic(mbs, time_step_settings(1e-4, t_end), basis=VariableBasis(50, threshold_rel=DEFAULT_THRESHOLD_REL) if basis == "variable" else None)
        probe = result.arrays()["sensor_values"][:, 0, :]
        data[name] = probe[EVERY - 1::EVERY]
        print(name, probe.shape, float(np.abs(probe).max()))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out, **data)
    print("wrote", args.out, Path(args.out).stat().st_size, "bytes")


if __name__ == "__main__":
    main()
