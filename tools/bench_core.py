"""Stepping wall time of the rotor cases on this checkout against another checkout (the code before a
redesign), in one run: alternating repeats in fresh processes, medians and ratios.

    python tools/bench_core.py --baseline /path/to/old/checkout [--repeats 5] [--projection off]

Each process runs every case twice: the first run carries the process's one-time costs (numba loading the
kernels from its cache), the second (" warm") is what a run costs once they are paid.

``--projection off`` switches this checkout's velocity/acceleration projection (SPEC §10) off: the code
before issue 10 has none, so that is the like-for-like comparison (the baseline ignores the setting).
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

SNIPPET = r"""
import json, sys
from fncf_exu.rotor.model import rotor_modal_model
from fncf_exu.rotor.cases import rotor_cyclic_system
from fncf_exu.solvers.basis import DEFAULT_THRESHOLD_REL, VariableBasis
from fncf_exu.system import SolveDynamic, time_step_settings
model = rotor_modal_model(50)
project = sys.argv[2] == "on"
out = {}
for run in ("", " warm"):          # the first run of a process, then a second one
    for name in sys.argv[1].split(","):
        basis = VariableBasis(50, threshold_rel=DEFAULT_THRESHOLD_REL) if name == "variable" else None
        settings = time_step_settings(1e-4, 1.0)
        settings.timeIntegration.generalizedAlpha.projectVelocityAcceleration = project
        result = SolveDynamic(rotor_cyclic_system(model), settings, basis=basis)
        out[name + run] = result.info["wall_time_s"]
print(json.dumps(out))
"""


def measure(checkout, cases, projection="on"):
    env = dict(os.environ, PYTHONPATH=str(checkout), OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")  # same BLAS for both
    out = subprocess.run([sys.executable, "-c", SNIPPET, ",".join(cases), projection], env=env, capture_output=True,
                         text=True, check=True, cwd=checkout)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--baseline", required=True, help="checkout of the code to compare against")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--cases", default="fixed,variable")
    p.add_argument("--projection", choices=("on", "off"), default="on", help="this checkout's projection")
    args = p.parse_args()
    here = Path(__file__).resolve().parents[1]
    base = args.cases.split(",")
    cases = base + [c + " warm" for c in base]
    times = {(who, c): [] for who in ("baseline", "this") for c in cases}
    measure(here, base, args.projection), measure(Path(args.baseline), base)        # compile and cache both once
    for r in range(args.repeats):
        for who, path in (("baseline", Path(args.baseline)), ("this", here)) if r % 2 == 0 else \
                (("this", here), ("baseline", Path(args.baseline))):
            for c, t in measure(path, base, args.projection).items():
                times[(who, c)].append(t)
    for c in cases:
        b, t = statistics.median(times[("baseline", c)]), statistics.median(times[("this", c)])
        print(f"rotor-cyclic {c:14s} baseline {b:.3f} s  this {t:.3f} s  ratio {t / b:.3f}  "
              f"(this: {', '.join(f'{x:.3f}' for x in times[('this', c)])}; baseline: "
              f"{', '.join(f'{x:.3f}' for x in times[('baseline', c)])})")


if __name__ == "__main__":
    main()
