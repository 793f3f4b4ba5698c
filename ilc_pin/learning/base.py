"""The learner's view of the system and the base class of every feedforward update."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from ilc_pin.sim.feedback import Feedback
from ilc_pin.model.outputs import OutputMap
from ilc_pin.model.robot import Robot
from ilc_pin.trial import Trial


@dataclass(frozen=True)
class LearnerModel:
    """What the learner knows: its own model (never the plant's), the output map and dT.

    robot: the learner's robot for a torque-driven plant, or None for the kinematic model
    (18), whose input is a joint acceleration (B2 = I). feedback and u_limit: the feedback
    law running in the loop and the input limit |u_i| <= u_limit[i] (None: unlimited), for
    updates that use the closed-loop linearization (`linearization.py`); substeps: RK4
    steps per sample of the learner's model (stiff URDF friction, `gains.substeps`).
    input_gain: P with plant input = P u_ff + u_fb (None: identity), e.g. a position
    servo's stiffness when the learned signal is a joint offset (`channel.py`).
    """

    robot: Robot | None
    output: OutputMap
    dt: float
    nv: int
    feedback: Feedback | None = None
    u_limit: np.ndarray | None = None
    substeps: int = 1
    input_gain: np.ndarray | None = None

    def B2_all(self, q: np.ndarray) -> np.ndarray:
        """Lower block of B(x) = [0; B2] for the learned signal: M(q_k)^-1 P or P (P the
        input gain, default I), shape (K, nv, nv)."""
        P = np.eye(self.nv) if self.input_gain is None else self.input_gain
        if self.robot is None:
            return np.broadcast_to(P, (len(q), self.nv, self.nv))
        return np.linalg.inv(np.array([self.robot.M(qk) for qk in q])) @ P

    def GPhi_all(self, q: np.ndarray, v: np.ndarray, B2: np.ndarray | None = None) -> np.ndarray:
        """G(x_k) Phi(x_k) with Phi = dT [0; B2], shape (K, 2m, nv)."""
        B2 = self.B2_all(q) if B2 is None else B2
        G = self.output.G_all(q, v)
        return self.dt * (G[:, :, self.nv:] @ B2)


def robot_adds_gravity(learner: LearnerModel, robot: Robot) -> bool:
    """Whether the robot adds gravity to the input itself: the learner's model has none
    and the URDF's model has (the safety gate then counts a joint's torque as input plus
    gravity, and `constraints.effort: urdf` bounds the same)."""
    if learner.robot is None:
        return False
    return (not np.any(learner.robot.model.gravity.linear)
            and bool(np.any(robot.model.gravity.linear)))


class Update(ABC):
    """One additive feedforward correction, computed from a finished trial."""

    @abstractmethod
    def delta(self, trial: Trial) -> np.ndarray:
        """The change of u_ff, shape (N, nv)."""


class ProbingUpdate(Update):
    """An update that learns from the plant's response to probe trials played after each
    learning trial (model-free ILC, `model_free.py`): the loop plays
    `probe_input(trial, probes)` for each of the `probes` probes in turn, then adds
    `delta_probed(trial, probes)`. `observe` sees every finished learning trial with its
    probes, in order (also when a run is resumed), so what the update calibrates on its
    first probes is the same after a resume."""

    probes: int = 1

    @abstractmethod
    def probe_input(self, trial: Trial, probes: list[Trial]) -> np.ndarray:
        """The learned signal of the next probe of `trial` (len(probes) already played),
        shape (N, nv)."""

    @abstractmethod
    def delta_probed(self, trial: Trial, probes: list[Trial]) -> np.ndarray:
        """The change of u_ff from `trial` and its probes, shape (N, nv)."""

    def observe(self, trial: Trial, probes: list[Trial]) -> None:
        """A learning trial and all its probes have been played (default: nothing)."""

    def delta(self, trial: Trial) -> np.ndarray:
        from ilc_pin.errors import ConfigError

        raise ConfigError(f"{type(self).__name__} learns from probe trials; it is played by "
                          "the learning loop (LearningLoop.next_trial), not from one trial")
