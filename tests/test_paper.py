"""The paper's robust qualitative results (Example 1) and the real-robot configs."""

from __future__ import annotations

import pytest

from conftest import PAPER, ROOT
from ilc_pin.config.sections import load_config
from ilc_pin.experiment import build_experiment


def run(path, tmp_path):
    cfg = load_config(path)
    return build_experiment(cfg).loop.run(tmp_path / cfg.name, cfg.resolved())


def test_law_2a_the_newton_method_diverges(tmp_path) -> None:
    assert run(PAPER / "ex1b_law2a.yaml", tmp_path)["stop_reason"] == "diverged"


def test_law_2b_converges_below_1e_minus_4(tmp_path) -> None:
    s = run(PAPER / "ex1b_law2b.yaml", tmp_path)
    assert s["converged"] and s["J"][-1] < 1e-4


def test_learning_beats_feedback_only_by_orders_of_magnitude(tmp_path) -> None:
    feedback = run(PAPER / "ex1b_feedback_only.yaml", tmp_path)["J"][0]
    for name in ("ex1b_law2b", "ex1b_law1a_law2b", "ex1b_law1a"):
        assert run(PAPER / f"{name}.yaml", tmp_path)["J"][-1] < feedback / 50, name


def test_law_1a_without_feedback_converges_on_the_weakly_damped_arm(tmp_path) -> None:
    assert run(PAPER / "ex1a_law1a.yaml", tmp_path)["converged"]


def test_law_1a_cannot_converge_when_the_arm_starts_at_rest(tmp_path) -> None:
    """docs/paper-reading.md, reading 2: e0 != 0 breaks law 1; law 2.b still converges."""
    assert not run(PAPER / "readings" / "ex1b_law1a_at_rest.yaml", tmp_path)["converged"]
    assert run(PAPER / "readings" / "ex1b_law2b_at_rest.yaml", tmp_path)["converged"]


def test_gravity_does_not_essentially_change_learning(tmp_path) -> None:
    """Remark 2: with in-plane gravity 2.b still converges, in a similar number of trials."""
    plain = run(PAPER / "ex1b_law2b.yaml", tmp_path)
    gravity = run(ROOT / "configs" / "ex1b_law2b_gravity.yaml", tmp_path)
    assert gravity["converged"] and abs(gravity["iterations"] - plain["iterations"]) <= 5
    assert gravity["J"][0] > plain["J"][0]  # feedback alone suffers from gravity


@pytest.mark.parametrize("name", ["ur5_joint_circle", "panda_joint_circle"])
def test_real_robot_joint_circles_converge_with_gravity_and_pd(name, tmp_path) -> None:
    cfg = load_config(ROOT / "configs" / f"{name}.yaml")
    assert cfg.robot.gravity[2] < 0 and cfg.feedback.type == "pd"
    s = build_experiment(cfg).loop.run(tmp_path / name, cfg.resolved())
    assert s["converged"] and s["J"][-1] < cfg.stop.tolerance <= 1e-4
