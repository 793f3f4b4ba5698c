"""Make the guide's replay screenshot (docs/replay.png) with the project's own tooling.

    PYTHONPATH=. python scripts/replay_screenshot.py [--out docs/replay.png]

Runs scripts/replay_screenshot.yaml (a UR5, about 1 s), exports its replay with
`ilc_pin.viewer.export_html`, and photographs the page in headless Chromium (/usr/bin/chromium)
halfway through the first shown iteration, when the arm lags its ghost the most. The grid
is hidden: SwiftShader, the software WebGL used headless, draws it only partly.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from ilc_pin.learn import run_config  # noqa: E402
from ilc_pin.viewer import replay_scene  # noqa: E402
from ilc_pin.viewer.browser import screenshot_page  # noqa: E402
from ilc_pin.viewer.html import write_page  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(HERE / "replay_screenshot.yaml"))
    parser.add_argument("--run", help="an existing result folder instead of running --config")
    parser.add_argument("--iterations", default="0,5,last")
    parser.add_argument("--at", type=float, default=0.5,
                        help="fraction of the first shown iteration to show (default 0.5)")
    parser.add_argument("--out", default=str(HERE.parent / "docs" / "replay.png"))
    parser.add_argument("--size", default="1200x720", help="WIDTHxHEIGHT in pixels")
    args = parser.parse_args(argv)
    width, height = (int(v) for v in args.size.split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(args.run) if args.run else run_config(
            Path(args.config), Path(tmp) / "run")[1]
        scene = replay_scene(run, args.iterations)
        page = write_page(scene, Path(tmp) / "replay.html")
        t = scene.timeline.time_of(0, args.at * scene.replay.segments[0].T)
        out = screenshot_page(page, args.out, t=t, size=(width, height), hide=("/Grid",))
    print(f"wrote {out} (iterations {scene.replay.indices}, t = {t:.2f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
