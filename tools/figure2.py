"""Seed Figure 2 from a variable-basis run folder: probe deflection of the fixed and variable bases,
and the active mode count below.

    python tools/figure2.py DIR [--out DIR/figure2.png]

``fncf-exu run ... --basis variable`` writes ``result.npz`` and, from its fixed-basis reference run,
``reference.npz`` into DIR, and draws the same figure with the same function
(:func:`fncf_exu.app.plots.plot_figure2`).
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

from fncf_exu.app.plots import plot_figure2
from fncf_exu.app.run import check_output_dir, figure2_title
from fncf_exu.app.tooling import run_tool
from fncf_exu.errors import SettingsError


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run_dir", help="a folder written by fncf-exu run --basis variable")
    p.add_argument("--out", default=None, help="the PNG to write (default: RUN_DIR/figure2.png)")
    args = p.parse_args(argv)
    run = Path(args.run_dir)
    for name in ("summary.json", "result.npz"):
        if not (run / name).is_file():
            raise SettingsError(f"{str(run)!r} is not a run folder: it has no {name}")
    summary = json.loads((run / "summary.json").read_text())
    if not (run / "reference.npz").is_file():
        why = ("it ran the fixed basis" if summary.get("basis") != "variable"
               else "it was run with --no-reference or did not complete")
        raise SettingsError(f"{str(run)!r} has no reference.npz ({why}); figure 2 needs a run with "
                            f"--basis variable and its fixed-basis reference")
    variable, fixed = dict(np.load(run / "result.npz")), dict(np.load(run / "reference.npz"))
    out = Path(args.out) if args.out else run / "figure2.png"
    check_output_dir(out.parent)
    plot_figure2(fixed, variable, out, probe_node=summary["probe_node"], title=figure2_title(summary))
    print(f"wrote {out}")
    return out


if __name__ == "__main__":
    sys.exit(run_tool(main, "figure2.py"))
