"""Output maps y = g(x) and their Jacobians G(x) = dg/dx (paper eq. 4).

Joint space: y = [q; v], G = I (with continuous joints y = [theta; v], theta the joint
angles, nv values: `AngleOutput`). Task space (`TaskOutput`): y = [p; p_dot] of a frame.
Batched methods take time-major stacks: q of shape (K, nq), v of shape (K, nv).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ilc_pin.model.robot import Robot


class OutputMap(ABC):
    """y = g(x) with m position coordinates: y = [y1; y2], shape (2 m,)."""

    m: int

    @property
    def ny(self) -> int:
        return 2 * self.m

    @abstractmethod
    def measure(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """y at one state, shape (2 m,)."""

    def measure_all(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """y along a trajectory, shape (K, 2 m)."""
        return np.array([self.measure(qk, vk) for qk, vk in zip(q, v)])

    @abstractmethod
    def G_all(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """G(x_k) = dg/dx along a trajectory, shape (K, 2 m, 2 nv)."""

    @abstractmethod
    def initial_velocity(self, q0: np.ndarray, r2_0: np.ndarray) -> np.ndarray:
        """The joint velocity that puts the output on the reference velocity r2(0)."""


class JointOutput(OutputMap):
    """Joint-space tracking, y = x = [q; v] and G = I (paper Example 1)."""

    def __init__(self, nv: int) -> None:
        self.m = nv
        self.nv = nv

    def measure(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.concatenate((q, v))

    def measure_all(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.hstack([q, v])

    def G_all(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.broadcast_to(np.eye(2 * self.nv), (len(q), 2 * self.nv, 2 * self.nv))

    def initial_velocity(self, q0: np.ndarray, r2_0: np.ndarray) -> np.ndarray:
        return np.array(r2_0, dtype=float)


class AngleOutput(JointOutput):
    """Joint-space tracking for arms with continuous joints (nq > nv): y = [theta; v], the
    joint angles theta (nv,) read from the configuration q (nq,) by Pinocchio's
    `difference`, within pi of `around` (the start angles), so a continuous joint's angle
    does not jump at +-pi. G = I (tangent coordinates)."""

    def __init__(self, robot: "Robot", around: np.ndarray) -> None:
        super().__init__(robot.nv)
        self.robot = robot
        self.around = np.asarray(around, float).copy()

    def measure(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.concatenate((self.robot.angles(q, self.around), v))

    def measure_all(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.hstack([self.robot.angles(q, self.around), v])
