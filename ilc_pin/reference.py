"""Reference trajectories r(t) = [r1(t); r2(t)]: position and velocity of the output.

Every reference is sampled on the trial grid t_k = k dT, k = 0..N, giving `r` of shape
(N + 1, 2 m) with m output coordinates: columns [r1 | r2].
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np


class Reference(ABC):
    """A reference trajectory of m coordinates."""

    @property
    @abstractmethod
    def m(self) -> int:
        """Number of output position coordinates."""

    @abstractmethod
    def position(self, t: np.ndarray) -> np.ndarray:
        """r1(t), shape (len(t), m)."""

    @abstractmethod
    def velocity(self, t: np.ndarray) -> np.ndarray:
        """r2(t) = d r1 / dt, shape (len(t), m)."""

    def sample(self, t: np.ndarray) -> np.ndarray:
        """r = [r1 | r2] at the times t [s], shape (len(t), 2 m)."""
        return np.hstack([self.position(t), self.velocity(t)])


@dataclass(frozen=True)
class Circle(Reference):
    """The paper's circle (17) in coordinates `axes` of `start`; the others stay at `start`.

        r1(t) = [a (1 - cos(w t)); a sin(w t)] + r1(0)

    a: radius [rad or m]; w: angular rate [rad/s]; start: r1(0), shape (m,).
    """

    start: np.ndarray
    amplitude: float
    omega: float
    axes: tuple[int, int] = (0, 1)

    @property
    def m(self) -> int:
        return len(self.start)

    def position(self, t: np.ndarray) -> np.ndarray:
        r = np.tile(np.asarray(self.start, float), (len(t), 1))
        i, j = self.axes
        r[:, i] += self.amplitude * (1.0 - np.cos(self.omega * t))
        r[:, j] += self.amplitude * np.sin(self.omega * t)
        return r

    def velocity(self, t: np.ndarray) -> np.ndarray:
        r = np.zeros((len(t), self.m))
        i, j = self.axes
        r[:, i] = self.amplitude * self.omega * np.sin(self.omega * t)
        r[:, j] = self.amplitude * self.omega * np.cos(self.omega * t)
        return r


@dataclass(frozen=True)
class RampStep(Reference):
    """Example 1C: a ramp whose velocity steps at t_s (continuous position).

        r1(t) = start + v_before t                         for t <= t_s
        r1(t) = start + v_before t_s + v_after (t - t_s)   for t > t_s
    """

    start: np.ndarray
    v_before: np.ndarray
    v_after: np.ndarray
    t_step: float

    @property
    def m(self) -> int:
        return len(self.start)

    def position(self, t: np.ndarray) -> np.ndarray:
        before = np.minimum(t, self.t_step)[:, None]
        after = np.maximum(t - self.t_step, 0.0)[:, None]
        return np.asarray(self.start) + before * self.v_before + after * self.v_after

    def velocity(self, t: np.ndarray) -> np.ndarray:
        return np.where((t <= self.t_step)[:, None], self.v_before, self.v_after) * np.ones(
            (len(t), self.m)
        )


@dataclass(frozen=True)
class Cosine(Reference):
    """A smooth rest-to-rest-like motion per coordinate, starting at rest:

        r1(t) = start + amplitude (1 - cos(w t)) / 2,   r2(0) = 0
    """

    start: np.ndarray
    amplitude: np.ndarray
    omega: float

    @property
    def m(self) -> int:
        return len(self.start)

    def position(self, t: np.ndarray) -> np.ndarray:
        return np.asarray(self.start) + 0.5 * np.outer(1.0 - np.cos(self.omega * t), self.amplitude)

    def velocity(self, t: np.ndarray) -> np.ndarray:
        return 0.5 * self.omega * np.outer(np.sin(self.omega * t), self.amplitude)
