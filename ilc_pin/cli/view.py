"""The `view` and `export-html` subcommands.

This module is imported whenever the CLI parser is built, so it imports nothing heavy:
the viewer (and meshcat) load only when one of these commands runs.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from pathlib import Path
from typing import Any

from ilc_pin.errors import IlcError

MIN_SPEED, MAX_SPEED = 0.01, 100.0
"""Playback speeds `view` and `export-html` accept (a slower one makes a huge animation)."""

ITERATIONS_HELP = ("iterations to replay, in order: comma-separated trial numbers and the "
                   "words first, last, best (lowest J), all (default: first,last)")

VIEW_EPILOG = """examples:
  ilc-pin view runs/ex1b_law2b                      first and last iteration
  ilc-pin view runs/ex1b_law2b --iterations 0,5,last --speed 0.5
"""

EXPORT_EPILOG = """examples:
  ilc-pin export-html runs/ex1b_law2b -o replay.html
  ilc-pin export-html runs/ur5 -o ur5.html --iterations all
"""


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("result_dir", metavar="RESULT_DIR",
                   help="a result folder written by `ilc-pin run` (interrupted runs too)")
    p.add_argument("--iterations", default=None, help=ITERATIONS_HELP)
    p.add_argument("--frame", default=None,
                   help="frame whose path is traced (default: the task frame, else the "
                        "robot's end effector)")
    p.add_argument("--speed", type=float, default=1.0,
                   help=f"playback speed, 1 = real time, {MIN_SPEED:g} to {MAX_SPEED:g} "
                        "(default: %(default)s)")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `view` and `export-html` to the `ilc-pin` parser."""
    raw = argparse.RawDescriptionHelpFormatter
    p = subparsers.add_parser(
        "view", help="replay iterations of a run in 3-D in the browser (meshcat)",
        description="Start a meshcat server on 127.0.0.1 and replay the chosen iterations: "
        "the arm with its URDF geometry, each iteration's end-effector path (red for the "
        "first chosen -> blue for the last), the reference path (green) and, for joint-space "
        "runs, a translucent arm at the reference joints. Open the printed URL; play, pause "
        "and scrub under Open Controls > Animations. Ctrl-C stops the server.",
        epilog=VIEW_EPILOG, formatter_class=raw)
    _common(p)
    p.add_argument("--port", type=tcp_port, default=7000,
                   help="web port to try first; a busy port moves to the next free one "
                        "(default: %(default)s)")
    p.set_defaults(func=cmd_view)

    p = subparsers.add_parser(
        "export-html", help="write a self-contained HTML replay (no server, no network)",
        description="Write the same replay as `ilc-pin view` into one HTML file that plays "
        "offline in any browser with WebGL. UR5-sized meshes make a file of about 10 MB.",
        epilog=EXPORT_EPILOG, formatter_class=raw)
    _common(p)
    p.add_argument("-o", "--out", default=None,
                   help="HTML file to write (default: RESULT_DIR/replay.html)")
    p.set_defaults(func=cmd_export_html)


def describe(scene: Any) -> str:
    """One paragraph on what the replay shows."""
    rp = scene.replay
    parts = []
    for s, start in zip(rp.segments, scene.timeline.starts):
        J = f"J = {s.J:.3e}" if math.isfinite(s.J) else "diverged"
        parts.append(f"{s.index} ({J}, from t = {start:.2f} s)")
    state = rp.run.summary.get("stop_reason", "no summary")
    n = len(rp.run.trials)
    note = "" if state not in ("running", "interrupted", "no summary") else \
        f" The run did not finish ({state}): showing its {n} finished trials."
    ghost = ", ghost arm at the reference joints" if rp.q_ref is not None else ""
    return (f"{rp.run.name}: {rp.robot.name}, {rp.output_type}-space run, traced frame "
            f"'{rp.frame}'. Iterations {', '.join(parts)}; "
            f"{scene.timeline.duration:.2f} s of animation; reference in green{ghost}.{note}")


def cmd_view(args: argparse.Namespace) -> int:
    from ilc_pin.viewer import show

    try:
        live = show(args.result_dir, args.iterations, port=args.port, frame=args.frame,
                    speed=_speed(args.speed))
    except KeyboardInterrupt:  # show() stops a server it had started
        print("\ninterrupted", file=sys.stderr)
        return 130
    # A plain `kill` must also stop the server: SIGTERM exits through `finally`. (Were we
    # killed with SIGKILL, the server notices that its parent is gone and exits.)
    previous = signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))
    try:
        print(describe(live.scene))
        if live.server.port != args.port:
            print(f"port {args.port} is busy: using port {live.server.port}")
        print(f"open {live.url}  (server pid {live.pid}; Ctrl-C stops it)", flush=True)
        while live.server.alive():
            time.sleep(0.25)
        print("error: the meshcat server stopped unexpectedly", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("\nstopped the meshcat server")
        return 0
    finally:
        live.close()
        signal.signal(signal.SIGTERM, previous)


def cmd_export_html(args: argparse.Namespace) -> int:
    from ilc_pin.viewer import replay_scene
    from ilc_pin.viewer.html import write_page

    out = Path(args.out) if args.out else Path(args.result_dir) / "replay.html"
    scene = replay_scene(args.result_dir, args.iterations, frame=args.frame,
                         speed=_speed(args.speed))
    write_page(scene, out)  # atomic; a full disk or read-only folder is a ResultsError
    print(describe(scene))
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB); open it in a browser")
    return 0


def _speed(speed: float) -> float:
    if not MIN_SPEED <= speed <= MAX_SPEED:
        raise IlcError(f"--speed must be between {MIN_SPEED:g} and {MAX_SPEED:g} (1 = real "
                       f"time), got {speed:g}")
    return speed


def tcp_port(text: str) -> int:
    """An argparse type: a TCP port 1..65535 (0 would listen on a port nobody is told)."""
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{port} is not a TCP port; give one in 1..65535")
    return port
