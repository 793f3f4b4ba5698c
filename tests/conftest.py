"""Shared fixtures: paths of the repository and a helper to build configs in tests."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "configs" / "paper"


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
