"""Replay a result folder in 3-D with meshcat: live in the browser, or as one HTML file.

    from ilc_pin import viewer
    viewer.export_html("runs/ex1b_law2b", "replay.html", iterations="0,5,last")
    live = viewer.show("runs/ex1b_law2b", iterations="0,last")  # a server on 127.0.0.1
    print(live.url)        # open it; in a notebook, `live` renders as an iframe
    live.close()           # stops the server (also done at exit, and if we are killed)

Each chosen iteration plays in turn: the arm follows the trial's q(t), its end-effector path
is a tube (red for the first chosen iteration -> blue for the last), the reference path is a
green tube and, for joint-space runs, a translucent green "ghost" arm follows the reference
joints. meshcat is imported only when a scene is built.
"""

from __future__ import annotations

import html
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

from ilc_pin.viewer.runs import load_finished_run, parse_iterations
from ilc_pin.viewer.scene import Replay, Segment, load_replay
from ilc_pin.viewer.server import MeshcatServer, ViewerError
from ilc_pin.viewer.timeline import Timeline, build_timeline

if TYPE_CHECKING:
    from ilc_pin.viewer.draw import ReplayScene

Iterations = str | Sequence[int | str] | None

__all__ = ["LiveReplay", "MeshcatServer", "Replay", "Segment", "Timeline", "ViewerError",
           "build_timeline", "export_html", "load_finished_run", "load_replay",
           "parse_iterations", "replay_scene", "show"]


def replay_scene(directory: str | Path, iterations: Iterations = None, *,
                 frame: str | None = None, speed: float = 1.0, fps: int = 30,
                 hold: float = 0.5, play: bool = True) -> "ReplayScene":
    """Build the meshcat commands of a replay (see `load_replay` and `build_timeline`)."""
    from ilc_pin.viewer.draw import build_scene

    replay = load_replay(directory, iterations, frame)
    return build_scene(replay, build_timeline(replay, fps, speed, hold), play)


def export_html(directory: str | Path, out: str | Path, iterations: Iterations = None,
                **options: object) -> Path:
    """Write a self-contained replay page (no server, no network) to `out`; returns it.
    `options` are those of `replay_scene` (frame, speed, fps, hold, play)."""
    from ilc_pin.viewer.html import write_page

    return write_page(replay_scene(directory, iterations, **options), out)  # type: ignore[arg-type]


def show(directory: str | Path, iterations: Iterations = None, *, port: int = 7000,
         **options: object) -> "LiveReplay":
    """Start a meshcat server on 127.0.0.1 (port, or the next free one) showing the replay."""
    scene = replay_scene(directory, iterations, **options)  # type: ignore[arg-type]
    server = MeshcatServer(port).start()
    try:
        server.send(scene.commands)
    except BaseException:
        server.stop()
        raise
    return LiveReplay(scene, server)


class LiveReplay:
    """A replay being served: `url`, `pid` of the server, `close()` (or use `with`)."""

    def __init__(self, scene: "ReplayScene", server: MeshcatServer) -> None:
        self.scene = scene
        self.server = server

    @property
    def url(self) -> str:
        return self.server.web_url

    @property
    def pid(self) -> int | None:
        return self.server.pid

    def close(self) -> None:
        self.server.stop()

    def __enter__(self) -> "LiveReplay":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        s = self.server
        busy = f", port {s.requested_port} was busy" if s.port != s.requested_port else ""
        state = "running" if s.alive() else "stopped"
        return f"<LiveReplay {self.url} (server pid {self.pid}, {state}{busy})>"

    def _repr_html_(self) -> str:
        return (f'<iframe src="{html.escape(self.url)}" style="width: 100%; height: 480px; '
                'border: none"></iframe>')
