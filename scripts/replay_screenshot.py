"""Make the guide's replay screenshot (docs/replay.png) with the project's own tooling.

    PYTHONPATH=. python scripts/replay_screenshot.py [--out docs/replay.png]

Runs scripts/replay_screenshot.yaml (a UR5, about 1 s), exports its replay page with
`ilc_pin.viewer.export_html`, and photographs it in headless Chromium (/usr/bin/chromium)
at --at of the shown iteration (by default halfway through the first one, when the arm
lags its ghost the most).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from ilc_pin.learn import run_config
from ilc_pin.viewer import export_html, page_data
from ilc_pin.viewer.browser import screenshot_page


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(HERE / "replay_screenshot.yaml"))
    parser.add_argument("--run", help="an existing result folder instead of running --config")
    parser.add_argument("--iterations", default="0,5,last")
    parser.add_argument("--at", type=float, default=0.5,
                        help="fraction of the first shown iteration to show (default 0.5)")
    parser.add_argument("--out", default=str(HERE.parent / "docs" / "replay.png"))
    parser.add_argument("--iteration", type=int, default=None,
                        help="the shown iteration to stop at (default: the first chosen)")
    parser.add_argument("--size", default="1400x820", help="WIDTHxHEIGHT in pixels")
    args = parser.parse_args(argv)
    width, height = (int(v) for v in args.size.split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(args.run) if args.run else run_config(
            Path(args.config), Path(tmp) / "run")[1]
        page = export_html(run, Path(tmp) / "replay.html", args.iterations)
        data = page_data(run, args.iterations)
        shown = args.iteration if args.iteration is not None else min(data["initial"])
        t = args.at * data["T"]
        out = screenshot_page(page, args.out, t=t, iteration=shown, size=(width, height))
    print(f"wrote {out} (iterations {data['initial']}, iteration {shown} at t = {t:.2f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
