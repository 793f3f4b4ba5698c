"""The replay page as one self-contained HTML file: meshcat's browser viewer (three.js),
uPlot (vendored, MIT licence in vendor/LICENSE), the page's script and style and the data
of `bundle.py`, all inline. It loads nothing from anywhere; a live page (`live.py`) is the
same file, which also polls its server for new trials.

The page exposes `window.ilcViewer` (state(), seek(t), show(iteration), choose([...]),
partPoses(), marker(), plots) and sets `document.body.dataset.ready` once it is drawn.
"""

from __future__ import annotations

import html
import importlib.util
import json
from pathlib import Path
from typing import Any

from ilc_pin.errors import IlcError
from ilc_pin.store.results import atomic_write

HERE = Path(__file__).resolve().parent
VENDOR = HERE / "vendor"
STATIC = HERE / "static"

PAGE = """<!DOCTYPE html>
<html lang="en">
<head><meta charset="utf-8"><title>{title}</title>
<style>{uplot_css}</style>
<style>{css}</style></head>
<body>
<header><b id="title"></b> <span id="status"></span> <span id="live"></span></header>
<main>
 <section id="view">
  <div id="scene"></div>
  <div id="legend">
   <div><i id="legend-trace"></i>tool path of the shown iterations (first red, last blue)</div>
   <div><i style="background:#1a9e40"></i>reference path (beads)</div>
   <div id="legend-ghost"><i style="background:#f08c00;opacity:.55"></i>ghost arm: reference joints</div>
   <div><i style="background:#111;border-radius:50%;width:10px"></i>tool marker</div>
   <div>world axes: x red, y green, z blue</div>
  </div>
  <div id="bar">
   <button id="play">&#9654; play</button>
   <input id="time" type="range" min="0" max="1000" value="0" aria-label="time">
   <span id="clock"></span>
   <label>speed <select id="speed"><option>0.1</option><option>0.25</option><option>0.5</option>
     <option selected>1</option><option>2</option><option>4</option></select></label>
   <button id="prev" title="previous shown iteration">&#9664;&#9664;</button>
   <span id="shown"></span>
   <button id="next" title="next shown iteration">&#9654;&#9654;</button>
  </div>
  <div id="choose">iterations:
   <select id="preset"><option value="">choose…</option><option value="first,last">first, last</option>
    <option value="best">first, best</option><option value="last">last</option><option value="all">all</option></select>
   <span id="follow-box"><label><input id="follow" type="checkbox" checked> follow the latest trial</label></span>
   <span id="iterations"></span>
  </div>
 </section>
 <section id="plots">
  <div id="plot-J"></div>
  <div id="axis-key"></div>
  <div id="plot-E"></div>
  <div id="plot-U"></div>
  <div id="verdict"></div>
 </section>
</main>
<script>{viewer_js}</script>
<script>{uplot_js}</script>
<script>window.ilcData = {data}; window.ilcLive = {live};</script>
<script>{replay_js}</script>
</body>
</html>
"""


class PageError(IlcError):
    """A file the page is built from is missing (a broken installation)."""


def page(data: dict[str, Any], live: dict[str, Any] | None = None) -> str:
    """The whole page for `bundle.FolderFeed.page_data()`; live: {"poll_ms": ...} or None."""
    return PAGE.format(
        title=html.escape(f"ilc-pin replay: {data['run']}"),
        uplot_css=_read(VENDOR / "uPlot.min.css"), css=_read(STATIC / "replay.css"),
        viewer_js=_script(meshcat_script()), uplot_js=_script(_read(VENDOR / "uPlot.iife.min.js")),
        data=js_literal(data), live=js_literal(live), replay_js=_script(_read(STATIC / "replay.js")))


def write_page(data: dict[str, Any], path: str | Path) -> Path:
    """Write `page(data)` to path (parent folders created) atomically: a full disk or a
    read-only folder is a `ResultsError` and an earlier page stays intact. Returns the path."""
    text = page(data).encode("utf-8")
    return atomic_write(Path(path), lambda f: f.write(text), ".html")


def meshcat_script() -> str:
    """meshcat's bundled browser client (three.js included), as shipped with meshcat."""
    spec = importlib.util.find_spec("meshcat")
    if spec is None or spec.origin is None:
        raise PageError("meshcat is not installed; `pip install meshcat`")
    return _read(Path(spec.origin).parent / "viewer" / "dist" / "main.min.js")


def js_literal(data: Any) -> str:
    """JSON for inside <script>: every character that can end the script or open an HTML
    comment or tag there (<, >, &, and the JS line terminators) is escaped."""
    text = json.dumps(data, allow_nan=False)
    for char, code in (("<", "\\u003c"), (">", "\\u003e"), ("&", "\\u0026"),
                       ("\u2028", "\\u2028"), ("\u2029", "\\u2029")):
        text = text.replace(char, code)
    return text


def _script(text: str) -> str:
    return text.replace("</script", "<\\/script")


def _read(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except OSError as exc:
        raise PageError(f"cannot read {path} ({exc.strerror}); reinstall ilc_pin "
                        "(`pip install --force-reinstall ilc_pin`)") from exc
