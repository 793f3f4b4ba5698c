"""A replay as one self-contained HTML page: meshcat's viewer script, the scene commands
(msgpack, base64) and a legend, all inline. It needs no server and loads nothing else.

The page exposes `viewer` (meshcat's; `viewer.animator.seek(t)`, `.pause()`, `.duration`) and
`ilcReplay` (segment start times, colours, scene paths), and sets `document.body.dataset.ready`
once every command has been applied.
"""

from __future__ import annotations

import base64
import html
import importlib.util
import json
import math
from pathlib import Path
from typing import Any

import umsgpack

from ilc_pin.store.results import atomic_write
from ilc_pin.viewer.draw import ReplayScene
from ilc_pin.viewer.geometry import REFERENCE_RGB
from ilc_pin.viewer.server import ViewerError

PAGE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>
  body {{ margin: 0; }}
  #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
  #ilc-legend {{ position: absolute; left: 12px; bottom: 12px; padding: 8px 12px;
    background: rgba(255, 255, 255, 0.85); border-radius: 6px; font: 13px sans-serif;
    color: #222; pointer-events: none; }}
  #ilc-legend b {{ display: block; margin-bottom: 4px; }}
  #ilc-legend span {{ display: inline-block; width: 22px; height: 6px; margin-right: 6px;
    vertical-align: middle; border-radius: 3px; }}
</style></head>
<body>
<div id="meshcat-pane"></div>
<div id="ilc-legend">{legend}</div>
<script>{viewer_js}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var ilcReplay = {meta};
(function () {{
  var commands = {commands};
  for (var i = 0; i < commands.length; i++) {{
    var text = atob(commands[i]);
    var bytes = new Uint8Array(text.length);
    for (var j = 0; j < text.length; j++) bytes[j] = text.charCodeAt(j);
    viewer.handle_command_bytearray(bytes);
  }}
  document.body.dataset.ready = "1";
}})();
</script>
</body>
</html>
"""


def replay_metadata(scene: ReplayScene) -> dict[str, Any]:
    """What a page (or a test) needs to know about the replay: times [s], paths, colours."""
    tl, rp = scene.timeline, scene.replay
    return {
        "run": rp.run.name, "robot": rp.robot.name, "frame": rp.frame,
        "output": rp.output_type, "fps": tl.fps, "speed": tl.speed, "duration": tl.duration,
        "segments": [{"iteration": s.index, "J": s.J if math.isfinite(s.J) else None,
                      "T": s.T, "start": start, "color": _css(c)}
                     for s, start, c in zip(rp.segments, tl.starts, scene.colors)],
        "paths": {"robot": scene.robot_path, "ghost": scene.ghost_path,
                  "reference": scene.reference_path, "traces": list(scene.trace_paths)},
    }


def legend_html(scene: ReplayScene) -> str:
    """Legend: run and robot, the reference colour, one line per iteration with its J."""
    rp = scene.replay
    ref = "reference" + (" (ghost arm: reference joints)" if rp.q_ref is not None else "")
    lines = [f"<b>{html.escape(rp.run.name)}: {html.escape(rp.robot.name)}, "
             f"frame {html.escape(rp.frame)}</b>", _swatch(REFERENCE_RGB, ref)]
    for s, c in zip(rp.segments, scene.colors):
        J = f"J = {s.J:.3g}" if math.isfinite(s.J) else "diverged"
        lines.append(_swatch(c, f"iteration {s.index} ({J})"))
    return "<br>".join(lines)


def page(scene: ReplayScene) -> str:
    """The whole HTML page as text."""
    encoded = [base64.b64encode(umsgpack.packb(c)).decode("ascii") for c in scene.commands]
    viewer_js = viewer_script().replace("</script", "<\\/script")
    return PAGE.format(title=html.escape(f"ilc-pin replay: {scene.replay.run.name}"),
                       legend=legend_html(scene), viewer_js=viewer_js,
                       meta=_js(replay_metadata(scene)), commands=_js(encoded))


def write_page(scene: ReplayScene, path: str | Path) -> Path:
    """Write `page(scene)` to path (parent folders created) atomically: a full disk or a
    read-only folder is a `ResultsError` and an earlier page stays intact. Returns the path."""
    text = page(scene).encode("utf-8")
    return atomic_write(Path(path), lambda f: f.write(text), ".html")


def viewer_script() -> str:
    """meshcat's bundled browser client (three.js included), as shipped with meshcat."""
    spec = importlib.util.find_spec("meshcat")
    if spec is None or spec.origin is None:
        raise ViewerError("meshcat is not installed; `pip install meshcat`")
    return (Path(spec.origin).parent / "viewer" / "dist" / "main.min.js").read_text()


def _js(data: Any) -> str:
    """JSON for inside <script>: every character that can end the script or open an HTML
    comment or tag there (<, >, &, and the JS line terminators) is escaped."""
    text = json.dumps(data)
    for char, code in (("<", "\\u003c"), (">", "\\u003e"), ("&", "\\u0026"),
                       ("\u2028", "\\u2028"), ("\u2029", "\\u2029")):
        text = text.replace(char, code)
    return text


def _css(rgb: tuple[float, ...]) -> str:
    return "#%02x%02x%02x" % tuple(int(round(255 * c)) for c in rgb[:3])


def _swatch(rgb: tuple[float, ...], text: str) -> str:
    return f'<span style="background:{_css(rgb)}"></span>{html.escape(text)}'
