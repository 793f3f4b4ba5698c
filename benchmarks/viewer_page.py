"""Size and load time of the replay page for the UR5 and Panda example runs.

Runs configs/ur5_joint_circle.yaml and configs/panda_joint_circle.yaml (1 kHz, 2 s; their
stop.max_iterations cut to --iterations, so the page carries that many trials + 1), writes
each page with `ilc-pin export-html`'s code, and opens it --repeats times in headless
Chromium (/usr/bin/chromium, SwiftShader WebGL, a fresh page each time). For each page it
prints: file size; build time (folder -> page, Python); "ready", from navigation start to
the page being drawn and interactive (`ilcViewer.ready`: meshes built, plots drawn, first
scene rendered); and "first frame", until the first animation frame after that. Targets:
at most 3 MB and ready within 3 s. The machine's load average is printed: the machine's
2 cores are shared, and on a busy machine the times scatter.

    python benchmarks/viewer_page.py [--iterations 20] [--repeats 5] [--keep DIR]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

CONFIGS = {"ur5": ROOT / "configs" / "ur5_joint_circle.yaml",
           "panda": ROOT / "configs" / "panda_joint_circle.yaml"}


def make_page(config: Path, folder: Path, iterations: int) -> tuple[Path, float, dict]:
    from ilc_pin.learn import run_config
    from ilc_pin.viewer import page_data
    from ilc_pin.viewer.page import write_page

    if not (folder / "summary.json").is_file():
        run_config(config, folder, overrides=[f"stop.max_iterations={iterations}"])
    start = time.perf_counter()
    data = page_data(folder)
    page = write_page(data, folder / "replay.html")
    return page, time.perf_counter() - start, data


def load_times(page: Path, repeats: int) -> list[tuple[float, float]]:
    """(ready, first frame) [s] from navigation start, per fresh page."""
    from playwright.sync_api import sync_playwright

    from ilc_pin.viewer import browser

    out = []
    with sync_playwright() as p:
        chromium = browser.launch(p)
        try:
            for _ in range(repeats):
                tab = chromium.new_page(viewport={"width": 1400, "height": 820})
                tab.goto(page.as_uri())
                browser.wait_ready(tab, timeout_s=120)
                tab.wait_for_function("() => window.ilcTimes && ilcTimes.firstFrame",
                                      timeout=120_000)
                t = tab.evaluate("() => [ilcViewer.readyAt, ilcTimes.firstFrame]")
                out.append((t[0] / 1000, t[1] / 1000))
                tab.close()
        finally:
            chromium.close()
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--keep", help="folder for the runs and pages (default: a temporary one)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(args.keep) if args.keep else Path(tmp)
        for name, config in CONFIGS.items():
            page, build_s, data = make_page(config, base / name, args.iterations)
            times = load_times(page, args.repeats)
            ready = statistics.median(t[0] for t in times)
            frame = statistics.median(t[1] for t in times)
            print(f"{name}: {page.stat().st_size / 1e6:.2f} MB, {len(data['trials'])} trials of "
                  f"{data['samples']} samples (stride {data['stride']}), {data['faces']} faces; "
                  f"build {build_s:.1f} s; ready {ready:.2f} s (min {min(t[0] for t in times):.2f},"
                  f" max {max(t[0] for t in times):.2f}), first frame {frame:.2f} s; "
                  f"load average {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
