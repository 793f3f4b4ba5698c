"""The `ilc-pin` command line: one module per subcommand, each with `register(subparsers)`
and a thin `cmd_*` over the Python API; `main(argv)` dispatches.

Errors a user can cause (`IlcError`) print one paragraph and exit with code 2; `--debug`
shows the traceback. Ctrl-C during a run keeps every finished trial (exit code 130).
Building the parser imports no subcommand's heavy dependencies (meshcat, matplotlib). To
run one subcommand, only that subcommand's parser is built (`command_in`).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from typing import Sequence

from ilc_pin._version import __version__
from ilc_pin.errors import IlcError

#: Subcommand modules of this package, in the order `ilc-pin --help` lists them.
COMMANDS = ("run", "step", "sweep", "reproduce", "plot", "view", "check", "robots")

EPILOG = """examples:
  ilc-pin run configs/paper/ex1b_law2b.yaml            learn, writing runs/ex1b_law2b/
  ilc-pin run configs/paper/ex1b_law2b.yaml --resume   continue an interrupted run
  ilc-pin reproduce --out runs/paper                   the paper's Example 1 table
"""


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The `ilc-pin` parser with every subcommand, or only the subcommand `only` (which
    parses that subcommand's arguments and prints its help alike)."""
    parser = argparse.ArgumentParser(
        prog="ilc-pin",
        description="Iterative learning control for URDF robot arms on Pinocchio: each trial "
                    "of a repeated task improves the feedforward torque.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--debug", action="store_true", help="show tracebacks and debug logs")
    parser.add_argument("--version", action="version", version=f"ilc-pin {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in (only,) if only else COMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def command_in(argv: Sequence[str]) -> str | None:
    """The subcommand argv runs, if nothing before it needs the whole parser: only
    `--debug` may come first (`--help`, `--version`, an abbreviation or an unknown name
    are answered by the whole parser, which lists every subcommand)."""
    for arg in argv:
        if arg != "--debug":
            return arg if arg in COMMANDS else None
    return None


def _lower_level(record: logging.LogRecord) -> bool:
    """What a person reads: `warning: ...`, not `WARNING ilc_pin.sim.fast.build: ...`
    (--debug keeps the logger's name)."""
    record.levelname_lower = record.levelname.lower()
    return True


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(command_in(argv))
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.debug else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s" if args.debug else
                        "%(levelname_lower)s: %(message)s")
    for handler in logging.getLogger().handlers:
        handler.addFilter(_lower_level)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args))
    except IlcError as exc:
        if args.debug:
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 2


#: The cyclic collector's first threshold while the program runs (Python's default: 700).
#: Start-up allocates some 10^5 long-lived objects (numpy, Pinocchio, the modules): with
#: the default, `ilc-pin run configs/paper/ex1b_law2b.yaml` makes 68 young and 6
#: middle-generation collections, ~15 ms for nothing; cyclic garbage still goes within
#: 10^5 allocations.
GC_THRESHOLD = 100_000


def entry() -> int:
    """The `ilc-pin` program (console script and `python -m ilc_pin`): `main`, with fewer
    cyclic collections (GC_THRESHOLD), then the objects still alive are frozen
    (`gc.freeze`), so the interpreter's collections at exit do not traverse numpy's,
    Pinocchio's and our modules' objects again: about 25 ms of a short command's wall
    time. Nothing is skipped: every file is closed and every exit handler runs as usual."""
    import gc

    gc.set_threshold(GC_THRESHOLD, *gc.get_threshold()[1:])
    code = main()
    gc.freeze()
    return code


if __name__ == "__main__":
    sys.exit(entry())
