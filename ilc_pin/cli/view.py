"""The `view` and `export-html` subcommands.

This module is imported whenever the CLI parser is built, so it imports nothing heavy:
the viewer loads only when one of these commands runs.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path
from typing import Any

from ilc_pin.errors import IlcError

MIN_SPEED, MAX_SPEED = 0.01, 100.0
"""Playback speeds `view` and `export-html` accept."""

ITERATIONS_HELP = ("iterations shown first (more can be chosen on the page): comma-separated "
                   "trial numbers and the words first, last, best (lowest J), all "
                   "(default: first,last)")

VIEW_EPILOG = """examples:
  ilc-pin view runs/ex1b_law2b                 serve the page; open the printed URL
  ilc-pin view runs/ur5 --port 0               any free port
  ilc-pin run configs/ur5_joint_circle.yaml --out runs/ur5 &  ilc-pin view runs/ur5
                                               watch a run as it goes
"""

EXPORT_EPILOG = """examples:
  ilc-pin export-html runs/ex1b_law2b -o replay.html
  ilc-pin export-html runs/ur5 -o ur5.html --iterations 0,5,last
"""


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("result_dir", metavar="RESULT_DIR",
                   help="a result folder written by `ilc-pin run`, `ilc-pin step` or a sweep "
                        "member (unfinished ones too)")
    p.add_argument("--iterations", default=None, help=ITERATIONS_HELP)
    p.add_argument("--frame", default=None,
                   help="frame whose path is traced (default: the task frame, else the "
                        "registry's tool centre point, else the robot's end effector)")
    p.add_argument("--speed", type=float, default=1.0,
                   help=f"initial playback speed, 1 = real time, {MIN_SPEED:g} to "
                        f"{MAX_SPEED:g} (default: %(default)s)")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `view` and `export-html` to the `ilc-pin` parser."""
    raw = argparse.RawDescriptionHelpFormatter
    p = subparsers.add_parser(
        "view", help="serve the replay page of a result folder, live while it is written",
        description="Serve the replay page on 127.0.0.1: the arm in 3-D with play/pause, "
        "a time slider, speed and the iterations to show; beside it J per trial, the "
        "tracking error and the command with its limits, following the time cursor. While "
        "a run, sweep member or step session writes into the folder, each new trial "
        "appears within a second, and the page says when the run stopped and why. "
        "Ctrl-C stops the server.",
        epilog=VIEW_EPILOG, formatter_class=raw)
    _common(p)
    p.add_argument("--port", type=tcp_port, default=7000,
                   help="web port to try first; a busy port moves to the next free one; 0: "
                        "any free port (default: %(default)s)")
    p.set_defaults(func=cmd_view)

    p = subparsers.add_parser(
        "export-html", help="write the replay page as one offline HTML file",
        description="Write the same page as `ilc-pin view` (without the live updates) into "
        "one HTML file that works offline in any browser with WebGL: every script and "
        "mesh is inside it (about 1 to 2 MB for UR5 or Panda).",
        epilog=EXPORT_EPILOG, formatter_class=raw)
    _common(p)
    p.add_argument("-o", "--out", default=None,
                   help="HTML file to write (default: RESULT_DIR/replay.html)")
    p.set_defaults(func=cmd_export_html)


def describe(data: dict[str, Any]) -> str:
    """One paragraph on what the page shows."""
    trials = data["trials"]
    J = [f"{t['J']:.3e}" if t["J"] is not None else "diverged" for t in trials]
    shown = data.get("initial") or sorted({0, len(trials) - 1})
    reason = data["status"].get("stop_reason") or "no summary"
    state = "still running" if reason == "running" else f"stopped: {reason}"
    ghost = ", ghost arm at the reference joints" if data["reference"]["q"] else ""
    return (f"{data['run']}: {data['robot']}, {data['kind']}, {data['output']}-space, traced "
            f"frame '{data['frame']}'. {len(trials)} trials ({state}); J from {J[0]} to "
            f"{J[-1]}; showing iterations {', '.join(map(str, shown))}{ghost}; "
            f"{data['faces']} mesh faces.")


def cmd_view(args: argparse.Namespace) -> int:
    from ilc_pin.viewer import show

    live = show(args.result_dir, args.iterations, port=args.port, frame=args.frame,
                speed=_speed(args.speed))
    # A plain `kill` must also stop the server cleanly: SIGTERM exits through `finally`.
    previous = signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))
    try:
        print(describe(live.feed.page_data()))
        if args.port not in (0, live.server.port):
            print(f"port {args.port} is busy: using port {live.server.port}")
        print(f"open {live.url}  (Ctrl-C stops the server)", flush=True)
        while live.server.alive():
            time.sleep(0.25)
        print("error: the viewer's server stopped unexpectedly", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("\nstopped the viewer")
        return 0
    finally:
        live.close()
        signal.signal(signal.SIGTERM, previous)


def cmd_export_html(args: argparse.Namespace) -> int:
    from ilc_pin.viewer import page_data
    from ilc_pin.viewer.page import write_page

    out = Path(args.out) if args.out else Path(args.result_dir) / "replay.html"
    data = page_data(args.result_dir, args.iterations, frame=args.frame,
                     speed=_speed(args.speed))
    write_page(data, out)  # atomic; a full disk or read-only folder is a ResultsError
    print(describe(data))
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB); open it in a browser")
    return 0


def _speed(speed: float) -> float:
    if not MIN_SPEED <= speed <= MAX_SPEED:
        raise IlcError(f"--speed must be between {MIN_SPEED:g} and {MAX_SPEED:g} (1 = real "
                       f"time), got {speed:g}")
    return speed


def tcp_port(text: str) -> int:
    """An argparse type: a TCP port 0..65535 (0: any free port, printed)."""
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{port} is not a TCP port; give one in 0..65535 "
                                         "(0: any free port)")
    return port
