"""Files ilc_pin writes honour the umask like any other tool's (results are for sharing)."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT


def _modes(folder: Path) -> dict[str, int]:
    return {str(p.relative_to(folder)): stat.S_IMODE(p.stat().st_mode)
            for p in folder.rglob("*") if p.is_file() and p.name != ".lock"}


@pytest.mark.parametrize("umask,mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_trials_summary_config_figures_and_the_page_get_the_umasks_mode(
        tmp_path, umask, mode) -> None:
    run = tmp_path / "run"
    code = f"""
import os, shutil, sys
os.umask({umask})
from ilc_pin.cli import main
assert main(["run", {str(ROOT / 'tests/data/planar_joint.yaml')!r}, "--out", {str(run)!r}, "--quiet"]) == 0
assert main(["plot", {str(run)!r}]) == 0
assert main(["export-html", {str(run)!r}, "-o", {str(run / 'replay.html')!r}]) == 0
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.returncode == 0, out.stderr
    modes = _modes(run)
    assert {"summary.json", "config.yaml", "replay.html"} <= set(modes)
    assert any(k.startswith("trials/") for k in modes) and any(k.startswith("plots/") for k in modes)
    assert set(modes.values()) == {mode}, modes
