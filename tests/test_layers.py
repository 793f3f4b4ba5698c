"""The package's layering (scripts/import_layers.py): no import circle, no upward import."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _layers():
    spec = importlib.util.spec_from_file_location("import_layers", ROOT / "scripts" / "import_layers.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["import_layers"] = mod
    spec.loader.exec_module(mod)
    return mod


layers = _layers()


def _package(tmp_path: Path, files: dict[str, str]) -> Path:
    root = tmp_path / "ilc_pin"
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return root


def test_the_package_has_no_import_circle():
    assert layers.circles(layers.imports(ROOT / "ilc_pin")) == []


def test_no_module_imports_a_layer_above_its_own():
    assert layers.upward(layers.imports(ROOT / "ilc_pin")) == []


def test_every_unit_of_the_package_is_in_a_layer():
    named = {u for _, units in layers.LAYERS for u in units}
    units = {p.stem if p.is_file() else p.name for p in (ROOT / "ilc_pin").iterdir()
             if (p.suffix == ".py" and p.stem != "__init__") or (p / "__init__.py").is_file()}
    assert units <= named, units - named


def test_nothing_below_the_composition_root_imports_it():
    graph = layers.imports(ROOT / "ilc_pin")
    root_rank = next(i for i, (_, u) in enumerate(layers.LAYERS) if "experiment" in u)
    below = {u for _, units in layers.LAYERS[:root_rank] for u in units}
    users = {m for m, targets in graph.items() if "ilc_pin.experiment" in targets}
    assert not {m for m in users if layers.unit(m) in below}


def test_a_circle_through_a_lazy_import_is_found(tmp_path):
    root = _package(tmp_path, {
        "__init__.py": "", "a.py": "from ilc_pin.b import x\n",
        "b.py": "def x():\n    from ilc_pin import a\n"})
    assert layers.circles(layers.imports(root)) == [["ilc_pin.a", "ilc_pin.b"]]


def test_a_circle_under_type_checking_and_relative_imports_is_found(tmp_path):
    root = _package(tmp_path, {
        "__init__.py": "", "m/__init__.py": "", "m/a.py": "from .b import y\n",
        "m/b.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from ..m.a import z\n"})
    assert layers.circles(layers.imports(root)) == [["ilc_pin.m.a", "ilc_pin.m.b"]]


def test_an_import_of_a_higher_layer_is_reported(tmp_path):
    root = _package(tmp_path, {
        "__init__.py": "", "model/__init__.py": "",
        "model/robot.py": "from ilc_pin.experiment import build_experiment\n",
        "experiment.py": "from ilc_pin.model.robot import Robot\n"})
    found = layers.upward(layers.imports(root))
    assert len(found) == 1 and "ilc_pin.model.robot imports ilc_pin.experiment" in found[0]


def test_a_unit_in_no_layer_is_reported(tmp_path):
    root = _package(tmp_path, {"__init__.py": "", "stray.py": "import os\n"})
    assert layers.upward(layers.imports(root)) == [
        "ilc_pin.stray: unit 'stray' is in no layer; add it to LAYERS"]


@pytest.mark.parametrize("text", ["import ilc_pin.model.robot\n",
                                  "from ilc_pin.model import robot\n"])
def test_both_import_forms_count(tmp_path, text):
    root = _package(tmp_path, {"__init__.py": "", "model/__init__.py": "",
                               "model/robot.py": "", "loop.py": text})
    assert layers.imports(root)["ilc_pin.loop"] == {"ilc_pin.model.robot"}
