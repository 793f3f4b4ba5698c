"""The `ilc-pin` command line: one function per subcommand, `main(argv)` dispatches.

Errors a user can cause (`IlcError`) print one paragraph and exit with code 2; `--debug`
shows the traceback. Ctrl-C during a run keeps every finished trial (exit code 130).
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Sequence

import numpy as np

from .errors import IlcError

if TYPE_CHECKING:
    from .loop import Progress

log = logging.getLogger("ilc_pin")

REPO_ROOT = Path(__file__).resolve().parent.parent
PAPER_CONFIGS = REPO_ROOT / "configs" / "paper"

EPILOG = """examples:
  ilc-pin run configs/paper/ex1b_law2b.yaml            learn, writing runs/ex1b_law2b/
  ilc-pin run configs/paper/ex1b_law2b.yaml --resume   continue an interrupted run
  ilc-pin reproduce --out runs/paper                   the paper's Example 1 table
"""


def _progress_line(p: Progress) -> str:
    t = p.trial
    J = f"{t.J:.4e}" if t.J == t.J else "diverged"
    phase = f"  [{p.phase}]" if p.phase != "tracking" else ""
    w = t.extra.get("manipulability")
    manip = f"  w_min = {np.nanmin(w):.3g}" if w is not None and np.isfinite(w).any() else ""
    return (f"iter {t.index:3d}  J = {J:>11}  best = {p.best_J:.4e}  "
            f"t = {p.elapsed:6.2f} s{manip}{phase}")


def run_config(config_path: Path, out: Path | None, resume: bool,
               echo: Callable[[str], None] | None) -> tuple[dict, Path]:
    """Load, build and run one config; returns (summary, result folder)."""
    from .config import load_config
    from .experiment import build_experiment

    cfg = load_config(config_path)
    out_dir = out if out is not None else Path("runs") / str(cfg.name)
    experiment = build_experiment(cfg)
    if echo:
        echo(f"{cfg.name}: {experiment.robot.name} ({experiment.robot.nv} joints), "
             f"N = {cfg.time.N} samples, writing {out_dir}")
    summary = experiment.loop.run(out_dir, cfg.resolved(), resume=resume,
                                  on_trial=(lambda p: echo(_progress_line(p))) if echo else None)
    return summary, out_dir


HINTS = {
    "diverged": lambda i: (
        "  hint: " + ("trial 0 already blew up: the feedback is too stiff for dt (or the arm "
                      "unstable without learning); lower the gains or dt" if i == 0 else
                      "learning drove the arm unstable: lower the learning gains, add velocity "
                      "feedback, or run `ilc-pin check CONFIG`")),
    "singular": lambda i: ("  hint: the arm reached a near-singular configuration; damp the "
                           "plant or the pseudoinverse (operator damping), or use redundancy"),
}


def _echo_until_closed() -> Callable[[str], None]:
    """print, but a closed stdout (`ilc-pin run ... | head`) silences it instead of
    stopping the run."""
    state = {"open": True}

    def echo(line: str) -> None:
        if state["open"]:
            try:
                print(line, flush=True)
            except BrokenPipeError:
                state["open"] = False
                sys.stdout = open(os.devnull, "w")  # noqa: SIM115 (lives as long as the process)
    return echo


def cmd_run(args: argparse.Namespace) -> int:
    echo = None if args.quiet else _echo_until_closed()
    try:
        summary, out_dir = run_config(Path(args.config), args.out and Path(args.out),
                                      args.resume, echo)
    except KeyboardInterrupt:
        print("\ninterrupted: every finished trial is kept; continue with --resume",
              file=sys.stderr)
        return 130
    J, best = summary["J"][-1], summary["best_J"]
    fmt = lambda x: "not finite" if x is None else f"{x:.4e}"  # noqa: E731
    print(f"{summary['stop_reason']} after {summary['iterations']} iterations: J = {fmt(J)} "
          + (f"(best {fmt(best)} at trial {summary['best_trial']}); "
             if summary["best_trial"] is not None else "(no trial finished finite); ")
          + f"results in {out_dir}")
    hint = HINTS.get(summary["stop_reason"])
    if hint and echo is not None:
        print(hint(summary["iterations"]))
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from .reproduce import reproduce

    configs = sorted(Path(args.configs).glob("*.yaml")) + sorted(Path(args.configs).glob("*/*.yaml"))
    if not configs:
        raise IlcError(f"no *.yaml configs in {args.configs}")
    start = time.perf_counter()
    table = reproduce(configs, Path(args.out), echo=None if args.quiet else print,
                      run_figures=args.run_figures)
    print(f"wrote {table} ({len(configs)} runs, {time.perf_counter() - start:.1f} s)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ilc-pin",
        description="Iterative learning control for URDF robot arms on Pinocchio: each trial "
                    "of a repeated task improves the feedforward torque.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--debug", action="store_true", help="show tracebacks and debug logs")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("run", help="learn from a YAML config, one line per iteration",
                       description="Run trials and learning updates until J < tolerance, the "
                       "iteration limit, divergence or (if enabled) no improvement. Every "
                       "finished trial is written to the output folder as it completes.")
    p.add_argument("config", help="YAML experiment config (see configs/)")
    p.add_argument("--out", help="result folder (default: runs/<config name>)")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted run in --out from its last finished trial")
    p.add_argument("--quiet", action="store_true", help="print only the final line")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("reproduce", help="run the paper's configs and write table.md",
                       description="Run every config in configs/paper/ and write "
                       "OUT/table.md comparing our J and iterations with the paper's.")
    p.add_argument("--out", default="runs/reproduce", help="output folder (default: %(default)s)")
    p.add_argument("--configs", default=str(PAPER_CONFIGS),
                   help="folder of configs to run (default: the paper's)")
    p.add_argument("--run-figures", action="store_true",
                   help="also write every run's own figures into the report (slower)")
    p.add_argument("--quiet", action="store_true", help="print only the final line")
    p.set_defaults(func=cmd_reproduce)

    for register in _extra_commands():
        register(sub)
    return parser


def _extra_commands() -> list[Callable[[argparse._SubParsersAction], None]]:
    """Subcommands that live with their feature (viewer, plots, check): each module has a
    `register(subparsers)`; they import their heavy dependencies only when run."""
    registers = []
    for name in ("viewer_cli", "plots_cli", "check_cli"):
        try:
            module = __import__(f"ilc_pin.{name}", fromlist=["register"])
        except ModuleNotFoundError as exc:
            if exc.name != f"ilc_pin.{name}":
                raise
            continue
        registers.append(module.register)
    return registers


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.debug else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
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


if __name__ == "__main__":
    sys.exit(main())
