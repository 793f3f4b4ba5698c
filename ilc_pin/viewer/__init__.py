"""The replay page of a result folder (run, session, sweep member): the arm in 3-D with
its own controls, beside plots of J per trial, the tracking error and the command, all
following the replay's time cursor. Served live (new trials appear as their files land)
or written as one offline HTML file.

    from ilc_pin import viewer
    viewer.export_html("runs/ex1b_law2b", "replay.html", iterations="0,5,last")
    live = viewer.show("runs/ex1b_law2b")   # a server on 127.0.0.1, in a thread
    print(live.url)        # open it; in a notebook, `live` renders as an iframe
    live.close()

meshcat (its browser script) and Playwright are used only when a page is built or opened.
"""

from __future__ import annotations

import html
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ilc_pin.viewer.runs import load_finished_run, parse_iterations
from ilc_pin.viewer.scene import Replay, Segment, load_replay

if TYPE_CHECKING:
    from ilc_pin.viewer.bundle import FolderFeed
    from ilc_pin.viewer.live import LiveServer

Iterations = str | Sequence[int | str] | None

__all__ = ["LiveReplay", "Replay", "Segment", "export_html", "load_finished_run",
           "load_replay", "page_data", "parse_iterations", "show"]


def feed(directory: str | Path, iterations: Iterations = None, *, frame: str | None = None,
         speed: float = 1.0) -> FolderFeed:
    """The folder as the page sees it, with the iterations shown first and the speed."""
    from ilc_pin.viewer.bundle import FolderFeed

    f = FolderFeed(directory, frame)
    sent = f.trials()
    f.options = {"initial": parse_iterations(iterations, len(sent),
                                             _J(sent)) if iterations is not None else None,
                 "speed": float(speed)}
    return f


def page_data(directory: str | Path, iterations: Iterations = None, **options: Any) -> dict:
    """Everything the page shows, as JSON-ready data (see `bundle.py`)."""
    return feed(directory, iterations, **options).page_data()


def export_html(directory: str | Path, out: str | Path, iterations: Iterations = None,
                **options: Any) -> Path:
    """Write the self-contained replay page (no server, nothing fetched) to `out`; returns
    it. options: frame (the traced frame), speed (initial playback speed)."""
    from ilc_pin.viewer.page import write_page

    return write_page(page_data(directory, iterations, **options), out)


def show(directory: str | Path, iterations: Iterations = None, *, port: int = 7000,
         **options: Any) -> LiveReplay:
    """Serve the live page on 127.0.0.1 (port, or the next free one; 0: any free port)."""
    from ilc_pin.viewer.live import LiveServer

    return LiveReplay(LiveServer(feed(directory, iterations, **options), port).start())


class LiveReplay:
    """A page being served: `url`, `feed`, `close()` (or use `with`)."""

    def __init__(self, server: LiveServer) -> None:
        self.server = server
        self.feed = server.feed

    @property
    def url(self) -> str:
        return self.server.url

    def close(self) -> None:
        self.server.stop()

    def __enter__(self) -> LiveReplay:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        s = self.server
        busy = f", port {s.requested_port} was busy" if s.requested_port not in (0, s.port) else ""
        return f"<LiveReplay {self.url} ({'running' if s.alive() else 'stopped'}{busy})>"

    def _repr_html_(self) -> str:
        return (f'<iframe src="{html.escape(self.url)}" style="width: 100%; height: 640px; '
                'border: none"></iframe>')


def _J(trials: list[dict]) -> Any:
    import numpy as np

    return np.array([t["J"] if t["J"] is not None else np.nan for t in trials])
