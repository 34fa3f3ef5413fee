"""Shared plumbing of the scripts in ``tools/``: where they write, and how they fail."""
import sys
from pathlib import Path

from fncf_exu.errors import FncfError, SettingsError

# the committed results the README shows (in a clone of the repository)
COMMITTED = Path(__file__).resolve().parents[2] / "benchmarks"


def add_output_options(parser, name):
    parser.add_argument("--out", default=None, help=f"output folder (default: out/{name})")
    parser.add_argument("--update-committed", action="store_true",
                        help=f"write into the repository's committed {COMMITTED.name}/ (the results the README shows)")


def output_dir(args, name, quick=False):
    """The checked, writable output folder of a tool: ``--out``, else out/NAME; the committed benchmarks/ only
    with ``--update-committed`` (and never for a --quick check)."""
    from fncf_exu.app.run import check_output_dir
    if args.update_committed:
        if args.out:
            raise SettingsError("--out and --update-committed exclude each other")
        if quick:
            raise SettingsError("a shortened run (--quick, or a --t-end other than the documented one) must not "
                                "replace the committed benchmarks")
        if not COMMITTED.is_dir():
            raise SettingsError(f"no committed results folder {str(COMMITTED)!r} (is this a clone of the repository?)")
        return check_output_dir(COMMITTED)
    return check_output_dir(args.out or Path("out") / name)


def run_tool(main, prog):
    """Run a tool's ``main``; a typed error becomes one line on stderr and exit code 2."""
    try:
        main(sys.argv[1:])
    except FncfError as err:
        print(f"{prog}: error: {type(err).__name__}: {err}", file=sys.stderr)
        return 2
    return 0
