"""Shared pieces of the norm-optimal ILC tests: configs from the paper's Example 1B, a
task-space output map (frame position in the plane), small closed-loop setups."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ilc_pin.config.sections import Config, parse_config
from ilc_pin.sim.feedback import PD
from ilc_pin.learning.base import LearnerModel
from ilc_pin.model.outputs import OutputMap
from ilc_pin.sim.plant import TorquePlant
from ilc_pin.model.robot import Robot, load_robot
from ilc_pin.trial import Trial
from ilc_pin.sim.rollout import TrialRunner

REPO = Path(__file__).resolve().parent.parent
PAPER = REPO / "configs" / "paper"
NOILC = REPO / "configs" / "noilc"


def config_data(path: Path) -> dict[str, Any]:
    return copy.deepcopy(yaml.safe_load(path.read_text()))


def config(data: dict[str, Any], base: Path = PAPER) -> Config:
    return parse_config(data, base, "test")


class PlanarTaskOutput(OutputMap):
    """y = [p; p_dot] of `frame`, p its world x, y; G = [[J, 0], [J_dot, J]] (exact, since J
    is the Jacobian of p)."""

    def __init__(self, robot: Robot, frame: str) -> None:
        self.robot, self.frame, self.m = robot, frame, 2

    def measure(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        J = self.robot.jacobian(q, self.frame)[:2]
        return np.concatenate([self.robot.frame_position(q, self.frame)[:2], J @ v])

    def G_all(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        G = []
        for qk, vk in zip(q, v):
            J = self.robot.jacobian(qk, self.frame)[:2]
            Jd = self.robot.jacobian_dot(qk, vk, self.frame)[:2]
            G.append(np.block([[J, np.zeros_like(J)], [Jd, J]]))
        return np.array(G)

    def initial_velocity(self, q0: np.ndarray, r2_0: np.ndarray) -> np.ndarray:
        return np.linalg.pinv(self.robot.jacobian(q0, self.frame)[:2]) @ r2_0


def closed_loop(robot: Robot, output: OutputMap, K: np.ndarray, dt: float, N: int,
                limit: np.ndarray | None, seed: int = 0,
                u_scale: float = 10.0) -> tuple[LearnerModel, TrialRunner, Trial]:
    """An exact-model loop with PD u_fb = K e, a smooth reference, and one trial driven by a
    seeded random feedforward of size u_scale [N m]."""
    nv = robot.nv
    t = np.arange(N + 1) * dt
    q0 = robot.neutral() + 0.4
    y0 = output.measure(q0, np.zeros(nv))
    m = output.m
    r = np.hstack([y0[:m] + 0.2 * np.sin(3 * t)[:, None], 0.6 * np.cos(3 * t)[:, None]
                   * np.ones(m)])
    fb = PD(K[:, :m], K[:, m:])
    learner = LearnerModel(robot, output, dt, nv, fb, limit)
    runner = TrialRunner(TorquePlant(robot, dt), output, fb, t, r, q0,
                         output.initial_velocity(q0, r[0, m:]), limit)
    u_ff = np.random.default_rng(seed).normal(0.0, u_scale, (N, nv))
    return learner, runner, runner.run(0, u_ff)


def planar(gravity: bool = True, damping: float | None = None) -> Robot:
    return load_robot("planar_2link", gravity=(0.0, -9.81, 0.0) if gravity else None,
                      damping=None if damping is None else {"joint1": damping,
                                                            "joint2": 2 * damping})
