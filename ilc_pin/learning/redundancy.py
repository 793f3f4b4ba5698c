"""Redundancy resolution by gradient projection (paper eq. 16, read as in
docs/paper-reading.md, reading 8): for a redundant arm, in addition to the tracking updates,

    u_k += alpha * P_k * grad_q w(q_{k+1}),    P_k = I - (G Phi)_k^+ (G Phi)_k

P_k projects onto the null space of G Phi (for the simplified G, the null space of J), so
the term leaves the first-order tracking error unchanged while it climbs the criterion w.
The gradient is taken with respect to q (w depends on positions only; its derivative with
respect to u_k through Phi = dT B vanishes) and the sign is + because w is maximised.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from ilc_pin.model.task import TaskOutput, manipulability
from ilc_pin.trial import Trial
from ilc_pin.learning.base import LearnerModel, Update
from ilc_pin.learning.operators import damped_pinv


class Criterion(ABC):
    """A scalar function w(q) to maximise along the trajectory."""

    @abstractmethod
    def value(self, q: np.ndarray) -> np.ndarray:
        """w at each sample, q shape (K, nq) -> (K,)."""

    def gradient(self, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
        """dw/dq by central differences, shape (K, nv)."""
        grad = np.empty(q.shape)
        for i in range(q.shape[1]):
            dq = np.zeros(q.shape[1])
            dq[i] = h
            grad[:, i] = (self.value(q + dq) - self.value(q - dq)) / (2 * h)
        return grad


@dataclass(frozen=True)
class Manipulability(Criterion):
    """w = sqrt(det(J J^T)) of the task Jacobian (Yoshikawa); 0 at singularities."""

    output: TaskOutput

    def value(self, q: np.ndarray) -> np.ndarray:
        return manipulability(self.output.jacobians(q))


@dataclass(frozen=True)
class JointLimitDistance(Criterion):
    """w = -(1 / 2n) sum_i ((q_i - c_i) / (q_max_i - q_min_i))^2: largest (0) at the centre
    c of the joint ranges. Its gradient is analytic."""

    q_min: np.ndarray
    q_max: np.ndarray

    def value(self, q: np.ndarray) -> np.ndarray:
        z = (q - 0.5 * (self.q_min + self.q_max)) / (self.q_max - self.q_min)
        return -0.5 * np.mean(z * z, axis=1)

    def gradient(self, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
        span = self.q_max - self.q_min
        return -(q - 0.5 * (self.q_min + self.q_max)) / (span * span * q.shape[1])


@dataclass(frozen=True)
class WeightedSum(Criterion):
    """w = sum_j weight_j w_j."""

    parts: tuple[tuple[float, Criterion], ...]

    def value(self, q: np.ndarray) -> np.ndarray:
        return sum(wt * c.value(q) for wt, c in self.parts)

    def gradient(self, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
        return sum(wt * c.gradient(q, h) for wt, c in self.parts)


def build_criterion(weights: Mapping[str, float], output: TaskOutput) -> Criterion:
    """A criterion from {name: weight}; names: manipulability, joint_limits."""
    lim = output.robot.limits
    make = {"manipulability": lambda: Manipulability(output),
            "joint_limits": lambda: JointLimitDistance(lim.q_min, lim.q_max)}
    parts = tuple((float(w), make[name]()) for name, w in weights.items())
    return parts[0][1] if len(parts) == 1 and parts[0][0] == 1.0 else WeightedSum(parts)


@dataclass(frozen=True)
class GradientProjection(Update):
    """delta_k = alpha P_k grad w(q_{k+1}); alpha [input units per unit of grad w]."""

    learner: LearnerModel
    criterion: Criterion
    alpha: float

    def delta(self, trial: Trial) -> np.ndarray:
        q, v = trial.q[:-1], trial.v[:-1]
        GPhi = self.learner.GPhi_all(q, v)
        P = np.eye(self.learner.nv) - damped_pinv(GPhi) @ GPhi
        grad = self.criterion.gradient(trial.q[1:])
        return self.alpha * np.einsum("kij,kj->ki", P, grad)
