"""Set-up and packaging: a machine without a C++ compiler, --version, the licence, and a
repository that stands alone (no paths of one machine, no notes that a clone lacks)."""

from __future__ import annotations

import importlib
import os
import re
import subprocess
import sys
import tomllib

import pytest
from pathlib import Path

from conftest import PAPER, ROOT as REPO

NOTICE = "fast rollout unavailable"


def _run(args: list[str], cache: Path, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, CXX=str(cache / "no-such-compiler"), ILC_PIN_CACHE=str(cache))
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300)


def test_set_up_without_a_compiler_succeeds_and_says_what_it_skipped(tmp_path) -> None:
    built = _run(["-m", "ilc_pin.sim.fast"], tmp_path / "cache", tmp_path)
    assert built.returncode == 0, built.stderr
    assert "skipped the compiled trial loop" in built.stdout
    assert "no C++ compiler" in built.stdout and "Python trial loop" in built.stdout
    required = _run(["-m", "ilc_pin.sim.fast", "--require"], tmp_path / "cache", tmp_path)
    assert required.returncode == 1 and "no C++ compiler" in required.stderr
    run = _run(["-m", "ilc_pin", "run", str(PAPER / "ex1b_feedback_only.yaml"),
                "--out", str(tmp_path / "r")], tmp_path / "cache", tmp_path)
    assert run.returncode == 0, run.stderr
    assert NOTICE not in run.stderr  # the set-up already said it
    assert "norm-optimal update" in built.stdout  # the second module is named too
    norm = _run(["-m", "ilc_pin", "run", str(REPO / "configs" / "panda_joint_circle.yaml"),
                 "--out", str(tmp_path / "n"), "--set", "stop.max_iterations=1",
                 "--set", "time.T=0.2"], tmp_path / "cache", tmp_path)
    assert norm.returncode == 0, norm.stderr
    assert "WARNING" not in norm.stderr and "compiling" not in norm.stderr, norm.stderr


def test_the_compiler_reports_its_progress_while_it_runs(caplog, monkeypatch) -> None:
    import time

    build = importlib.import_module("ilc_pin.sim.fast.build")

    monkeypatch.setattr(build, "PROGRESS_EVERY", 0.1)
    with caplog.at_level("WARNING", logger="ilc_pin.sim.fast.build"):
        code, err = build._run_compiler(["sh", "-c", "sleep 0.55; echo boom >&2; exit 3"],
                                        build.LINEARIZE, time.perf_counter())
    assert (code, err) == (3, "boom\n")
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) >= 3 and all("still compiling the norm-optimal update" in m for m in lines)


def test_a_compiler_past_its_deadline_is_killed_and_named(monkeypatch) -> None:
    import time

    build = importlib.import_module("ilc_pin.sim.fast.build")

    monkeypatch.setattr(build, "PROGRESS_EVERY", 0.1)
    start = time.perf_counter()
    with pytest.raises(build.BuildError, match="took longer than 0 s"):
        build._run_compiler(["sleep", "30"], build.ROLLOUT, start, timeout=0.3)
    assert time.perf_counter() - start < 5


def test_the_fallback_notice_appears_once_and_never_under_quiet(tmp_path) -> None:
    config = str(PAPER / "ex1b_feedback_only.yaml")
    quiet = _run(["-m", "ilc_pin", "run", config, "--out", str(tmp_path / "q"), "--quiet"],
                 tmp_path / "c1", tmp_path)
    assert quiet.returncode == 0 and NOTICE not in quiet.stderr
    assert len(quiet.stdout.strip().splitlines()) == 1
    runs = [_run(["-m", "ilc_pin", "run", config, "--out", str(tmp_path / f"r{i}")],
                 tmp_path / "c2", tmp_path) for i in range(2)]
    assert [r.returncode for r in runs] == [0, 0]
    assert runs[0].stderr.count(NOTICE) == 1
    assert NOTICE not in runs[1].stderr


def test_version_is_the_package_version() -> None:
    import ilc_pin

    out = subprocess.run([sys.executable, "-m", "ilc_pin", "--version"], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0
    assert out.stdout.strip() == f"ilc-pin {ilc_pin.__version__}"
    assert re.fullmatch(r"\d+\.\d+\.\d+", ilc_pin.__version__)


def test_the_licence_file_is_the_one_pyproject_declares() -> None:
    declared = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["license"]
    assert declared == "BSD-3-Clause"
    assert (REPO / "LICENSE").read_text().startswith("BSD 3-Clause License")


def _tracked_text_files() -> list[Path]:
    names = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True,
                           check=True).stdout.split()
    return [REPO / n for n in names if not n.startswith(".ci/")
            and Path(n).suffix in {".py", ".md", ".yaml", ".yml", ".toml", ".txt", ".cpp", ""}]


def test_the_repository_stands_alone() -> None:
    """No file of a clone points at the developers' machine or at notes a clone lacks."""
    bad = re.compile(r"\.\./shared|/work/|paper-reading note|\(note \d\)")
    hits = [f"{p.relative_to(REPO)}:{i}" for p in _tracked_text_files() if p.is_file()
            for i, line in enumerate(p.read_text(errors="replace").splitlines(), 1)
            if bad.search(line) and p.name != "test_setup.py"]
    assert hits == []
    assert (REPO / "docs" / "paper-reading.md").is_file()
