"""The templates learn on every arm of the README's table with only `robot.source` changed."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

from ilc_pin.config.sections import parse_config
from ilc_pin.experiment import build_experiment

TEMPLATES = Path(__file__).resolve().parent.parent / "configs" / "templates"
JOINT = ["planar_2link", "planar_3link", "ur3", "ur5", "ur10", "panda", "xarm7", "kinova",
         "tiago_arm", "solo_leg"]
TASK = [r for r in JOINT if r not in ("planar_2link", "solo_leg")]  # the arms with >= 3 DoF


def template(name: str, robot: str) -> dict:
    data = yaml.safe_load((TEMPLATES / f"{name}.yaml").read_text())
    data = copy.deepcopy(data)
    data["robot"]["source"] = robot
    return data


def test_the_templates_name_no_robot_but_in_robot_source() -> None:
    for name in ("joint_circle", "task_circle"):
        data = yaml.safe_load((TEMPLATES / f"{name}.yaml").read_text())
        assert set(data["robot"]) == {"source"}
        assert "start" not in data["reference"] and "initial_state" not in data
        assert all(data["feedback"][k] == "auto" for k in data["feedback"] if k[0] == "K")
        assert data["time"] == {"dt": 0.001, "T": 2.0} and "gravity" not in data["robot"]


@pytest.mark.slow
@pytest.mark.parametrize("space,robot", [("joint_circle", r) for r in JOINT]
                         + [("task_circle", r) for r in TASK])
def test_a_template_converges_on_the_arm(space: str, robot: str, tmp_path: Path) -> None:
    exp = build_experiment(parse_config(template(space, robot)))
    summary = exp.loop.run(tmp_path / "run", exp.resolved_config)
    assert summary["stop_reason"] == "converged", summary["J"]
    assert summary["J"][-1] < 1e-6 and summary["iterations"] <= 10
