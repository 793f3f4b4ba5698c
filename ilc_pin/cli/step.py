"""`ilc-pin step CONFIG --session DIR [--measured FILE]`: one step of learning on a real
robot: record the measured trial, learn, write the next command (a thin shell over
`ilc_pin.session.session.Session`). Exit code 3: the safety gate refused the command."""

from __future__ import annotations

import argparse
from pathlib import Path

#: Exit code when the safety gate refuses to write a command (2 stays "bad input").
REFUSED = 3


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "step", help="learn on a real robot: recorded trial in, next command out",
        description="Without --measured: start a session in DIR and write the first command "
        "(zero, learning.initial_u_ff, or the best feedforward of a simulated run with "
        "--seed). With --measured: record the trial played with the pending command, apply "
        "the configured learning updates and write DIR/command.npz and command.csv for the "
        "next trial, after the safety gate checked its predicted trial (exit code 3 and no "
        "file written if it would break a limit).")
    p.add_argument("config", help="YAML experiment config (see configs/robot/)")
    p.add_argument("--session", required=True, metavar="DIR", help="the session folder")
    p.add_argument("--measured", metavar="FILE",
                   help="the recorded trial: CSV, NPZ, ROS 1 .bag, ROS 2 bag folder, .db3 "
                        "or .mcap")
    p.add_argument("--seed", metavar="RUN_DIR",
                   help="start from the best feedforward of a finished `ilc-pin run`")
    p.add_argument("--rate", type=float, metavar="HZ",
                   help="also write the command resampled to the controller's rate")
    p.add_argument("--clip", action="store_true",
                   help="write a clipped command instead of refusing one that breaks a limit")
    p.add_argument("--force-next", action="store_true",
                   help="write a next command even though the stop rule says stop")
    p.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                   dest="overrides", help="override a config value, as `run --set` (VALUE "
                   "is YAML; recorded in the session's config.yaml): every step of a session "
                   "must give the same --set values")
    p.add_argument("--max-log-mb", type=float, metavar="MB", default=None,
                   help="size budget of the measured log (default 64 MB; a larger log is "
                        "refused before it is read)")
    p.set_defaults(func=cmd_step)


def cmd_step(args: argparse.Namespace) -> int:
    from ilc_pin.session.session import Session

    session = Session(Path(args.config), Path(args.session), args.overrides)
    result = session.step(args.measured and Path(args.measured), seed=args.seed,
                          clip=args.clip, force_next=args.force_next, rate_hz=args.rate,
                          max_log_mb=args.max_log_mb)
    for line in result.lines():
        print(line)
    return REFUSED if result.refused else 0
