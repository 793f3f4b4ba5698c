"""Headless Chromium for replay pages (screenshots, tests), through Playwright.

Uses the system browser (`CHROMIUM`, Debian's /usr/bin/chromium): Playwright's own browser
download is never needed. WebGL runs on SwiftShader. Playwright is imported lazily.
"""

from __future__ import annotations

import os
import time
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


def wait_static(page: Any, timeout_s: float = 30.0) -> None:
    """Wait until an exported replay page has applied its scene, then pause it at t = 0."""
    page.wait_for_function("() => document.body && document.body.dataset.ready === '1'",
                           timeout=timeout_s * 1000)
    settle(page)


def wait_live(page: Any, n_messages: int, timeout_s: float = 30.0) -> None:
    """Wait until the live page has received `n_messages` scene messages and they stopped
    coming (meshcat shows no other sign of being ready), then pause it at t = 0."""
    page.wait_for_function(f"() => window.viewer && viewer.num_messages_received >= {n_messages}",
                           timeout=timeout_s * 1000)
    last, stable_since = -1, time.monotonic()
    while time.monotonic() - stable_since < 0.3:
        count = page.evaluate("() => viewer.num_messages_received")
        if count != last:
            last, stable_since = count, time.monotonic()
        time.sleep(0.05)
    settle(page)


def settle(page: Any) -> None:
    """Pause the animation and let two frames render."""
    page.evaluate("() => { viewer.animator.pause(); viewer.animator.seek(0); }")
    next_frames(page)


def next_frames(page: Any, n: int = 2) -> None:
    page.evaluate("(n) => new Promise(done => { const step = k => k ? "
                  "requestAnimationFrame(() => step(k - 1)) : done(); step(n); })", n)


def seek(page: Any, t: float) -> None:
    """Show animation time t [s] (paused)."""
    page.evaluate("(t) => { viewer.animator.pause(); viewer.animator.seek(t); "
                  "viewer.set_dirty(); }", t)
    next_frames(page)


def set_visible(page: Any, path: str, visible: bool) -> None:
    """Show or hide a scene node by meshcat path ("/meshcat/ilc/robot")."""
    parts = [p for p in path.split("/") if p]
    page.evaluate("([parts, v]) => { viewer.set_property(parts, 'visible', v); "
                  "viewer.set_dirty(); }", [parts, visible])
    next_frames(page)


def screenshot_page(html_path: str | Path, png_path: str | Path, t: float | None = None,
                    size: tuple[int, int] = (1280, 800), scale: float = 1.0,
                    hide: tuple[str, ...] = ()) -> Path:
    """Open an exported replay page and save a PNG at animation time t [s] (None: t = 0),
    with the scene nodes `hide` (e.g. "/Grid") hidden."""
    from playwright.sync_api import sync_playwright

    from ilc_pin.safe_fs import check_path, write_bytes

    png_path = check_path(Path(png_path))  # a link at png_path is refused, never followed
    with sync_playwright() as p:
        browser = launch(p)
        try:
            page = browser.new_page(viewport={"width": size[0], "height": size[1]},
                                    device_scale_factor=scale)
            page.goto(Path(html_path).resolve().as_uri())
            wait_static(page)
            for path in hide:
                set_visible(page, path, False)
            seek(page, 0.0 if t is None else t)
            png = page.screenshot()
            write_bytes(png_path, png, fsync=False)  # atomic, not through a link
        finally:
            browser.close()
    return png_path
