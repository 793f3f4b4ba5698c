"""The user guide builds with `mkdocs build --strict` (no broken link, anchor or docstring),
and every page under docs/ is reachable from the navigation of mkdocs.yml."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT
from docs_pages import all_pages, docs_dir, nav_pages


def test_every_page_of_the_guide_is_in_the_navigation() -> None:
    missing = sorted(set(all_pages(ROOT)) - set(nav_pages(ROOT)))
    assert missing == [], f"pages under docs/ that no nav entry of mkdocs.yml reaches: {missing}"


def test_every_navigation_entry_is_a_page_of_the_guide() -> None:
    absent = [p for p in nav_pages(ROOT) if not (docs_dir(ROOT) / p).is_file()]
    assert absent == [], f"nav entries of mkdocs.yml without a page under docs/: {absent}"


def test_the_api_reference_lists_every_public_name() -> None:
    import ilc_pin

    page = (docs_dir(ROOT) / "api" / "index.md").read_text()
    listed = {line.strip()[2:] for line in page.splitlines() if line.startswith("        - ")}
    assert listed == set(ilc_pin.__all__) - {"__version__"}


def test_the_api_reference_has_a_page_for_every_subpackage() -> None:
    pages = (docs_dir(ROOT) / "api").glob("*.md")
    documented = {line.split("::: ")[1].strip() for p in pages
                  for line in p.read_text().splitlines() if line.startswith("::: ")}
    wanted = {f"ilc_pin.{name}" for name in ("config", "model", "sim", "io", "learning",
                                             "store", "session", "sweep")}
    assert wanted <= documented, wanted - documented


def test_every_link_of_the_readme_points_at_a_file_of_the_repository() -> None:
    import re

    text = (ROOT / "README.md").read_text()
    targets = [t.split("#")[0] for t in re.findall(r"\]\(([^)\s]+)\)", text)
               if not t.startswith(("http://", "https://", "#"))]
    assert targets, "the README links into the guide"
    assert [t for t in targets if not (ROOT / t).exists()] == []


@pytest.mark.slow
def test_the_guide_builds_strictly_without_a_warning(tmp_path: Path) -> None:
    pytest.importorskip("mkdocs", reason="the docs extra is not installed: "
                                         "pip install -e '.[docs]'")
    site = tmp_path / "site"
    env = dict(os.environ, PYTHONPATH=str(ROOT), NO_MKDOCS_2_WARNING="1")
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict",
                           "--config-file", str(ROOT / "mkdocs.yml"), "--site-dir", str(site)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=600,
                          check=False)
    log = done.stdout + done.stderr
    warnings = [line for line in log.splitlines() if line.startswith(("WARNING", "ERROR"))]
    assert done.returncode == 0 and warnings == [], log[-5000:]
    assert (site / "index.html").is_file() and (site / "architecture" / "index.html").is_file()
    api = (site / "api" / "index.html").read_text()
    assert 'id="ilc_pin.load_config"' in api and 'id="ilc_pin.Session"' in api
