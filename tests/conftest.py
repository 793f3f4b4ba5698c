"""Shared fixtures: repository paths, config helpers, result folders made once per session,
and a real headless browser.

Browser tests (`@pytest.mark.browser`) drive Debian's Chromium (/usr/bin/chromium) through
Playwright; they are skipped, saying why, when it is missing. Every page opened through
`open_page` records the URLs it requests (`page.requests`), and when a browser test fails
each page it used is saved as test-artifacts/<test>-<k>.png at the repository root.
"""

from __future__ import annotations

import copy
import os
import re
import select
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Iterator

import pytest
import yaml

from no_skip import pytest_make_collect_report, pytest_runtest_makereport  # noqa: F401

#: The cache (compiled loops, URDF check stamps; `ilc_pin.cache.cache_root`) of this test
#: session: a fresh temporary folder, so the suite never reads or writes the user's cache
#: (a stale stamp there would skip a URDF check). Set before any test runs; subprocesses
#: inherit it. Tests that need an empty cache of their own still set ILC_PIN_CACHE.
SESSION_CACHE = Path(tempfile.mkdtemp(prefix="ilc_pin-test-cache-"))
os.environ["ILC_PIN_CACHE"] = str(SESSION_CACHE)


def pytest_unconfigure(config: pytest.Config) -> None:
    shutil.rmtree(SESSION_CACHE, ignore_errors=True)


ROOT = Path(__file__).resolve().parent.parent


def read_line(stream: Any, seconds: float) -> str:
    """The next line a process writes to the pipe `stream`, within `seconds`: "" at the end
    of its output; the test fails when no whole line comes in time. Read straight from the
    file descriptor, byte by byte, so no buffer holds back what `communicate` reads later."""
    fd, out = stream.fileno(), bytearray()
    deadline = time.monotonic() + seconds
    while not out.endswith(b"\n"):
        left = deadline - time.monotonic()
        if left <= 0 or not select.select([fd], [], [], left)[0]:
            raise AssertionError(f"the process printed no whole line within {seconds} s "
                                 f"(so far: {bytes(out)!r})")
        chunk = os.read(fd, 1)
        if not chunk:
            break
        out += chunk
    return out.decode(errors="replace")


PAPER = ROOT / "configs" / "paper"
DATA = Path(__file__).resolve().parent / "data"
ARTIFACTS = ROOT / "test-artifacts"

_open_pages: list[Any] = []


def paper_config(name: str, **changes: Any) -> dict[str, Any]:
    """The YAML data of configs/paper/<name>.yaml with top-level sections updated."""
    data = yaml.safe_load((PAPER / f"{name}.yaml").read_text())
    for key, value in changes.items():
        data[key] = copy.deepcopy(value)
    return data


@pytest.fixture
def write_config(tmp_path: Path):
    """Write a config dict to a YAML file in tmp_path; returns its path."""
    def write(data: dict[str, Any], name: str = "config.yaml") -> Path:
        path = tmp_path / name
        path.write_text(yaml.safe_dump(data, sort_keys=False))
        return path
    return write


# ---- result folders ------------------------------------------------------------------

@pytest.fixture(scope="session")
def made_run(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str], Path]:
    """made_run("planar_joint") runs tests/data/planar_joint.yaml once per session and
    returns its result folder."""
    from ilc_pin.learn import run_config

    cache: dict[str, Path] = {}

    def make(name: str) -> Path:
        if name not in cache:
            out = tmp_path_factory.mktemp("runs") / name
            run_config(DATA / f"{name}.yaml", out)
            cache[name] = out
        return cache[name]

    return make


@pytest.fixture
def planar(made_run: Callable[[str], Path], tmp_path: Path) -> Path:
    """A private copy of the 4-trial planar run (tests may damage it)."""
    return Path(shutil.copytree(made_run("planar_joint"), tmp_path / "planar"))


def edit_config(run: Path, **sections: object) -> None:
    """Replace top-level sections of a result folder's config.yaml."""
    config = yaml.safe_load((run / "config.yaml").read_text())
    config.update(sections)
    (run / "config.yaml").write_text(yaml.safe_dump(config))


# ---- browser -------------------------------------------------------------------------

@pytest.fixture(scope="session")
def chromium() -> Iterator[Any]:
    """A headless Chromium (Playwright Browser) for the whole session."""
    from ilc_pin.viewer import browser as b

    if not b.chromium_available():
        pytest.skip(f"browser tests need Debian's Chromium at {b.CHROMIUM}: "
                    "`apt-get install -y chromium` (Playwright's own download is not used)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("browser tests need Playwright: `pip install playwright` "
                    "(no `playwright install`: the system Chromium is used)")
    with sync_playwright() as p:
        browser = b.launch(p)
        yield browser
        browser.close()


@pytest.fixture(scope="session")
def open_page(chromium: Any) -> Iterator[Callable[..., Any]]:
    """open_page(url, offline=False, size=(640, 480)) -> a Playwright page at url, each
    request URL (and websocket) it makes recorded in `page.requests`."""
    contexts = []

    def open_(url: str, offline: bool = False, size: tuple[int, int] = (640, 480)) -> Any:
        context = chromium.new_context(viewport={"width": size[0], "height": size[1]},
                                       offline=offline)
        contexts.append(context)
        page = context.new_page()
        page.requests = []
        page.on("request", lambda r: page.requests.append(r.url))
        page.on("websocket", lambda ws: page.requests.append(ws.url))
        _open_pages.append(page)
        page.goto(url)
        return page

    yield open_
    _open_pages.clear()
    for c in contexts:
        c.close()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[Any]) -> Iterator[None]:
    outcome = yield
    report = outcome.get_result()
    if report.failed and item.get_closest_marker("browser") and _open_pages:
        ARTIFACTS.mkdir(exist_ok=True)
        stem = re.sub(r"[^\w.-]+", "_", item.nodeid)
        for k, page in enumerate(_pages_of(item) or _open_pages):
            try:
                page.screenshot(path=str(ARTIFACTS / f"{stem}-{k}.png"))
            except Exception:  # a closed or crashed page has nothing to show
                pass


def _pages_of(item: pytest.Item) -> list[Any]:
    """The pages a test used: fixtures that are pages, or hold one as `.page`."""
    values = getattr(item, "funcargs", {}).values()
    pages = [getattr(v, "page", v) for v in values]
    return [p for p in pages if any(p is q for q in _open_pages)]


class ViewProcess:
    """`python -m ilc_pin view ARGS` in a subprocess, read until it prints its URL; `stop()`
    ends it by its pid (call it in a `finally`)."""

    def __init__(self, *args: str) -> None:
        import os
        import subprocess
        import sys

        env = dict(os.environ, PYTHONPATH=str(ROOT))
        self.proc = subprocess.Popen([sys.executable, "-m", "ilc_pin", "view", *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, env=env, cwd=ROOT)
        self.lines: list[str] = []
        try:
            while not self.lines or not self.lines[-1].startswith("open "):
                line = read_line(self.proc.stdout, 60)
                assert line, f"view exited: {self.lines} {self.proc.stderr.read()}"
                self.lines.append(line.strip())
        except BaseException:
            self.stop()
            raise
        self.url = self.lines[-1].split()[1]
        self.port = int(self.url.split(":")[2].split("/")[0])

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(10)
        self.proc.stdout.close()
        self.proc.stderr.close()


def process_running(pid: int) -> bool:
    """Whether pid is a live process (a zombie waiting to be reaped counts as gone)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False
