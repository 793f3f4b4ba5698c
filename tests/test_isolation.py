"""The test session's isolation (tests/conftest.py): its cache is a temporary folder of its
own, which subprocesses inherit, so no test reads or writes the user's cache."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

from conftest import SESSION_CACHE
from ilc_pin.cache import cache_root
from ilc_pin.model.registry import ROBOTS_DIR
from ilc_pin.model.robot import urdf_stamp, validate_urdf


def test_the_session_cache_is_a_temporary_folder_of_its_own() -> None:
    assert cache_root() == SESSION_CACHE
    assert SESSION_CACHE.is_relative_to(Path(tempfile.gettempdir()))
    assert SESSION_CACHE.name.startswith("ilc_pin-test-cache-")


def test_a_urdf_check_stamp_is_written_into_the_session_cache() -> None:
    urdf = ROBOTS_DIR / "planar_3link.urdf"
    validate_urdf(urdf)
    assert urdf_stamp(urdf).is_file() and urdf_stamp(urdf).is_relative_to(SESSION_CACHE)


def test_a_subprocess_inherits_the_session_cache() -> None:
    done = subprocess.run([sys.executable, "-c", "from ilc_pin.cache import cache_root; "
                           "print(cache_root())"], capture_output=True, text=True,
                          env=dict(os.environ), timeout=60)
    assert done.stdout.strip() == str(SESSION_CACHE), done.stderr
