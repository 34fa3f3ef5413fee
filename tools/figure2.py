"""Seed Figure 2 from a variable-basis run folder: probe deflection of the fixed and variable bases,
and the active mode count below.

    python tools/figure2.py DIR [--out DIR/figure2.png]

``fncf-exu run ... --basis variable`` writes ``result.npz`` and, from its fixed-basis reference run,
``reference.npz`` into DIR, and draws the same figure with the same function
(:func:`fncf_exu.app.plots.plot_figure2`).
"""
import argparse
import json
from pathlib import Path

import numpy as np

from fncf_exu.app.plots import plot_figure2


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run_dir")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    run = Path(args.run_dir)
    summary = json.loads((run / "summary.json").read_text())
    variable, fixed = dict(np.load(run / "result.npz")), dict(np.load(run / "reference.npz"))
    out = Path(args.out) if args.out else run / "figure2.png"
    plot_figure2(fixed, variable, out, probe_node=summary["probe_node"],
                 title=f"{summary['scenario']}, {summary['form']} form, {summary['modes']} modes, "
                       f"threshold_rel={summary.get('threshold_rel')}, error {summary['probe_error_vs_fixed']:.2%}")
    print(f"wrote {out}")
    return out


if __name__ == "__main__":
    main()
