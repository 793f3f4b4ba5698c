"""tests/no_skip.py: ILC_PIN_NO_SKIP=1 turns every kind of skip into a failure that names
the reason; without it a skip stays a skip; an expected failure stays one either way."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # each test runs pytest in a new process
TESTS = Path(__file__).resolve().parent

SKIPPING = '''
import pytest

def test_a_skip_call():
    pytest.skip("no widget here")

@pytest.mark.skipif(True, reason="never on this machine")
def test_a_skipif_mark():
    pass

@pytest.mark.skip(reason="switched off")
def test_a_skip_mark():
    pass

@pytest.fixture
def needs_tool():
    pytest.skip("the tool is missing")

def test_a_fixture_that_skips(needs_tool):
    pass

@pytest.mark.xfail(reason="known bug", strict=True)
def test_an_expected_failure():
    assert False

def test_a_pass():
    pass
'''
IMPORT = 'import pytest\npytest.importorskip("no_such_module_here")\n\ndef test_x():\n    pass\n'


def run_pytest(folder: Path, switch: str | None) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "ILC_PIN_NO_SKIP"}
    env["PYTHONPATH"] = str(TESTS)
    if switch is not None:
        env["ILC_PIN_NO_SKIP"] = switch
    return subprocess.run([sys.executable, "-m", "pytest", "-p", "no_skip", "-p",
                           "no:cacheprovider", "-rA", "-q", str(folder)],
                          capture_output=True, text=True, env=env, cwd=folder, timeout=120)


def test_with_the_switch_every_skip_fails_with_its_reason(tmp_path) -> None:
    (tmp_path / "test_skipping.py").write_text(SKIPPING)
    done = run_pytest(tmp_path, "1")
    out = done.stdout
    assert done.returncode == 1, out
    # a skip in the call is a failure; one in set-up (marks, fixtures) an error
    assert "1 failed, 1 passed, 1 xfailed, 3 errors" in out
    for reason in ("no widget here", "never on this machine", "switched off",
                   "the tool is missing"):
        assert f"ILC_PIN_NO_SKIP=1 makes every skip a failure: {reason}" in out, reason


def test_with_the_switch_a_module_skipped_at_collection_is_a_collection_error(tmp_path):
    """pytest.importorskip at the top of a module: the run stops with a collection error
    (exit 2) that names the missing module."""
    (tmp_path / "test_import.py").write_text(IMPORT)
    done = run_pytest(tmp_path, "1")
    assert done.returncode == 2, done.stdout
    assert ("ILC_PIN_NO_SKIP=1 makes every skip a failure: could not import "
            "'no_such_module_here'") in done.stdout


def test_without_the_switch_a_skip_stays_a_skip(tmp_path) -> None:
    (tmp_path / "test_skipping.py").write_text(SKIPPING)
    (tmp_path / "test_import.py").write_text(IMPORT)
    for switch in (None, "0", ""):
        done = run_pytest(tmp_path, switch)
        assert done.returncode == 0, done.stdout
        assert "1 passed, 5 skipped, 1 xfailed" in done.stdout
