"""The templates learn on every arm of their table (docs/guide/robots.md) with only
`robot.source` changed."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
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


def test_a_template_names_its_run_after_the_robot_so_two_arms_get_two_folders(
        tmp_path: Path, monkeypatch) -> None:
    from ilc_pin.learn import run_config

    monkeypatch.chdir(tmp_path)
    folders = []
    for robot in ("planar_2link", "planar_3link"):
        text = (TEMPLATES / "joint_circle.yaml").read_text().replace(
            "source: panda", f"source: {robot}")
        (tmp_path / "mine.yaml").write_text(text)
        summary, out = run_config(tmp_path / "mine.yaml",
                                  overrides=["stop.max_iterations=1", "time.T=0.2"])
        assert summary["iterations"] == 1
        folders.append(out)
    assert folders == [Path("runs/planar_2link_joint_circle"),
                       Path("runs/planar_3link_joint_circle")]
    assert all((tmp_path / f / "trials" / "trial_0001.npz").is_file() for f in folders)


@pytest.mark.parametrize("source,label", [("ur5", "ur5"), ("/x/y/my arm.urdf", "my_arm"),
                                          ("robots/planar_2link.urdf", "planar_2link")])
def test_the_robot_placeholder_of_a_name_is_the_robots_short_name(source, label) -> None:
    data = template("task_circle", "ur5")
    data["robot"]["source"] = source
    from ilc_pin.config.sections import _with_robot_name

    assert _with_robot_name(data)["name"] == f"{label}_task_circle"


def test_a_runs_config_yaml_records_what_auto_became_and_runs_again_as_it_is(
        tmp_path: Path) -> None:
    from ilc_pin.config.sections import load_config
    from ilc_pin.learn import run_config
    from ilc_pin.model.gains import gain_matrix

    text = (TEMPLATES / "task_circle.yaml").read_text().replace("source: panda",
                                                                "source: planar_3link")
    (tmp_path / "mine.yaml").write_text(text)
    summary, out = run_config(tmp_path / "mine.yaml", tmp_path / "run",
                              overrides=["stop.max_iterations=0", "time.T=0.2"])
    stored = yaml.safe_load((out / "config.yaml").read_text())
    chosen = stored["chosen"]
    assert stored["output"]["frame"] in (None, "auto") and stored["feedback"]["Kp"] == "auto"
    exp = build_experiment(load_config(out / "config.yaml"))  # the stored file is a config
    assert chosen["output"] == {"frame": exp.output.frame,
                                "axes": ["xyz"[a] for a in exp.output.axes]}
    np.testing.assert_allclose(chosen["q0"], exp.runner.q0, rtol=1e-11)
    m = len(exp.output.axes)
    np.testing.assert_allclose(gain_matrix(chosen["feedback"]["Kp"], m, m, "Kp"),
                               exp.feedback.K[:, :m], rtol=1e-11)
    # the chosen values, copied into their sections, give the same experiment
    data = yaml.safe_load(text)
    data["initial_state"] = {"q0": chosen["q0"]}
    data["output"].update(chosen["output"])
    data["feedback"].update(chosen["feedback"])
    again = build_experiment(parse_config(data))
    np.testing.assert_allclose(again.feedback.K, exp.feedback.K, rtol=1e-9)
    np.testing.assert_allclose(again.runner.q0, exp.runner.q0, rtol=1e-11)
