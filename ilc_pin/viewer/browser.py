"""Headless Chromium for replay pages (screenshots, tests, the benchmark), via Playwright.

Uses the system browser (`CHROMIUM`, Debian's /usr/bin/chromium): Playwright's own browser
download is never needed. WebGL runs on SwiftShader. Playwright is imported lazily.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

CHROMIUM = os.environ.get("ILC_PIN_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
]


def chromium_available() -> bool:
    return os.access(CHROMIUM, os.X_OK)


def launch(playwright: Any) -> Any:
    """A headless Chromium browser from a started `sync_playwright()`."""
    return playwright.chromium.launch(executable_path=CHROMIUM, headless=True,
                                      args=CHROMIUM_ARGS)


def wait_ready(page: Any, timeout_s: float = 30.0) -> None:
    """Wait until the replay page is drawn and interactive (`ilcViewer.ready`), then
    until it has rendered two more animation frames."""
    page.wait_for_function("() => window.ilcViewer && ilcViewer.ready === true",
                           timeout=timeout_s * 1000, polling=50)
    next_frames(page)


def next_frames(page: Any, n: int = 2) -> None:
    page.evaluate("(n) => new Promise(done => { const step = k => k ? "
                  "requestAnimationFrame(() => step(k - 1)) : done(); step(n); })", n)


def seek(page: Any, t: float, iteration: int | None = None) -> None:
    """Pause the page at trial time t [s] (of `iteration`, if given)."""
    if iteration is not None:
        page.evaluate("(i) => ilcViewer.show(i)", iteration)
    page.evaluate("(t) => ilcViewer.seek(t)", t)
    next_frames(page)


def screenshot_page(html_path: str | Path, png_path: str | Path, t: float | None = None,
                    iteration: int | None = None, size: tuple[int, int] = (1400, 820),
                    scale: float = 1.0) -> Path:
    """Open an exported replay page and save a PNG at trial time t [s] of `iteration`."""
    from playwright.sync_api import sync_playwright

    from ilc_pin.safe_fs import check_path, write_bytes

    png_path = check_path(Path(png_path))  # a link at png_path is refused, never followed
    with sync_playwright() as p:
        browser = launch(p)
        try:
            page = browser.new_page(viewport={"width": size[0], "height": size[1]},
                                    device_scale_factor=scale)
            page.goto(Path(html_path).resolve().as_uri())
            wait_ready(page)
            seek(page, 0.0 if t is None else t, iteration)
            write_bytes(png_path, page.screenshot(), fsync=False)  # atomic, not through a link
        finally:
            browser.close()
    return png_path
