"""`ilc-pin run CONFIG`: learn, one line per trial, every finished trial kept on disk.

Exit codes: 0 the run ended (converged or another stop rule: the final line says which);
2 an error the user can fix (bad config, folder in use, damaged results, disk full, over the
budget); 1 and 3 an external robot failed a trial or the safety gate refused a command;
130 Ctrl-C and 143 SIGTERM (e.g. `timeout`), both with summary.json saying
"interrupted" and every finished trial kept (continue with --resume).
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from pathlib import Path

from ilc_pin.store.budget import DEFAULT_DISK_MB, DEFAULT_MEMORY_MB
from ilc_pin.cli.common import echo_until_closed, fmt_J, progress_line


class Terminated(BaseException):
    """SIGTERM (e.g. from `timeout` or `kill`) during a run: raised by the signal handler
    so that the loop writes "interrupted" and keeps every finished trial, like Ctrl-C."""


PLANT_UNSTABLE = ("  hint: trial 0 blew up because the plant alone is unstable at dt: even "
                  "holding its gravity torque, without feedback, the simulation diverges "
                  "(stiff URDF joint friction on light links); set plant.substeps: auto "
                  "(the default) or a larger number, or lower dt; the gains are not the cause")

HINTS = {
    "diverged": lambda i: (
        "  hint: " + ("trial 0 already blew up: the feedback is too stiff for dt (or the arm "
                      "unstable without learning); lower the gains or dt" if i == 0 else
                      "learning drove the arm unstable: lower the learning gains, add velocity "
                      "feedback, or run `ilc-pin check CONFIG`")),
    "singular": lambda i: "",  # depends on the law: `singular_hint`
    "numerical_failure": lambda i: ("  hint: the learning update could not be computed "
                                    "(a singular or overflowing matrix); scale the weights "
                                    "(Q, R) or gains to moderate values"),
}


#: Exit codes of runs stopped by an external robot (`plant.type: external`): the robot side
#: failed a trial (1), or the safety gate refused the next command (3, as `ilc-pin step`).
EXIT_CODES = {"robot_failed": 1, "refused": 3}


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("run", help="learn from a YAML config, one line per iteration",
                              description="Run trials and learning updates until J < tolerance, "
                              "the iteration limit, divergence or (if enabled) no improvement. "
                              "Every finished trial is written to the output folder as it "
                              "completes. With plant.type external a robot outside this "
                              "process plays every trial (through the session of `ilc-pin "
                              "step`); exit code 1 if the robot side fails a trial, 3 if the "
                              "safety gate refuses a command.")
    p.add_argument("config", help="YAML experiment config (see configs/)")
    p.add_argument("--out", help="result folder (default: runs/<config name>)")
    again = p.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true",
                       help="continue an interrupted run in --out from its last finished "
                       "trial (the config must be the one it was started with)")
    again.add_argument("--restart", action="store_true",
                       help="start over: first delete the earlier run in --out (its trials, "
                       "summary.json and config.yaml; only in an ilc-pin result folder)")
    p.add_argument("--max-memory", type=float, metavar="MB", default=None,
                   help="memory budget per trial, estimated before the run starts "
                   f"(default: {DEFAULT_MEMORY_MB:.0f} MB)")
    p.add_argument("--max-disk", type=float, metavar="MB", default=None,
                   help=f"disk budget per trial file (default: {DEFAULT_DISK_MB:.0f} MB)")
    p.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                   dest="overrides", help="override a config value, e.g. --set "
                   "feedback.Kp=[400,400] --set learning.updates[0].R=1e-6 (VALUE is YAML; "
                   "recorded in the result's config.yaml)")
    p.add_argument("--quiet", action="store_true", help="print only the final line")
    p.set_defaults(func=cmd_run)


def cmd_run(args: argparse.Namespace) -> int:
    logger = logging.getLogger("ilc_pin")
    level = logger.level
    if args.quiet:  # only the final line: no warnings either (errors still print)
        logger.setLevel(logging.ERROR)
    try:
        return _run(args)
    finally:
        logger.setLevel(level)


def _run(args: argparse.Namespace) -> int:
    from ilc_pin.learn import run_config

    echo = None if args.quiet else echo_until_closed()
    previous = _on_sigterm()
    try:
        summary, out_dir = run_config(
            Path(args.config), args.out and Path(args.out), args.resume,
            on_trial=(lambda p: echo(progress_line(p))) if echo else None, on_start=echo,
            overrides=args.overrides, restart=args.restart,
            max_memory_mb=args.max_memory, max_disk_mb=args.max_disk)
    except (KeyboardInterrupt, Terminated) as exc:
        print(f"\n{'terminated' if isinstance(exc, Terminated) else 'interrupted'}: every "
              "finished trial is kept; continue with --resume", file=sys.stderr)
        return 128 + (signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    print(final_line(summary, out_dir))
    hint = HINTS.get(summary["stop_reason"])
    if hint and echo is not None:
        print(PLANT_UNSTABLE if summary.get("plant_alone_unstable") else
              singular_hint(out_dir) if summary["stop_reason"] == "singular" else
              hint(summary["iterations"]))
    if summary["stop_reason"] in EXIT_CODES:  # an external robot failed or was refused
        print(f"{summary['stop_reason']}: {summary.get('stop_detail', '')}\n"
              "  every finished trial is kept; fix the robot side and continue with --resume",
              file=sys.stderr)
        return EXIT_CODES[summary["stop_reason"]]
    return 0


def singular_hint(out_dir: Path) -> str:
    """What to change when the arm came near a singular posture, for the run's own laws
    (read from its config.yaml): the pseudoinverse-based laws can be damped, the
    model-based ones cannot be helped by that."""
    from ilc_pin.store.results import read_config

    try:
        laws = {u.get("law") for u in read_config(out_dir)["learning"]["updates"]}
    except Exception:  # a hint must never hide the final line
        laws = set()
    where = ("  hint: the arm came near a singular posture (its manipulability fell below "
             "output.singular_threshold times the start's); ")
    if laws and laws <= {"norm_optimal"}:
        return where + ("move or shrink the reference away from it (a template's "
                        "reference.fraction), start elsewhere (initial_state.q0) or track "
                        "fewer task axes; damping does not apply to norm-optimal ILC")
    return where + ("damp the pseudoinverse (the operator's damping), move or shrink the "
                    "reference, or use redundancy (gradient projection)")


def _on_sigterm() -> signal.Handlers | None:
    """Make SIGTERM raise `Terminated` (in the main thread only); returns the old handler."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum: int, frame: object) -> None:
        raise Terminated(signum)
    return signal.signal(signal.SIGTERM, handler)


def final_line(summary: dict, out_dir: Path) -> str:
    """`converged after 27 iterations: J = ... (best ... at trial ...); results in DIR`."""
    J, best = (summary["J"] or [None])[-1], summary["best_J"]
    marks = summary.get("J_relative_to") or []  # measured trials (plant.type: external)
    mark = (" (relative to a start found from the motion)"
            if marks and marks[-1] == "motion" else "")
    best_mark = (" (relative to a start found from the motion)"
                 if summary["best_trial"] is not None and summary["best_trial"] < len(marks)
                 and marks[summary["best_trial"]] == "motion" else "")
    probes = summary.get("probe_trials")
    also = f" and {probes} probe trials" if probes else ""
    return (f"{summary['stop_reason']} after {summary['iterations']} iterations{also}: J = "
            f"{fmt_J(J)}"
            f"{mark} "
            + (f"(best {fmt_J(best)}{best_mark} at trial {summary['best_trial']}); "
               if summary["best_trial"] is not None else
               "(no trial finished finite); " if summary["J"] else "(no trial recorded); ")
            + f"results in {out_dir}")
