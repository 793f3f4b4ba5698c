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

    a: radius [rad or m]; w: angular rate [rad/s]; start: r1(0), shape (m,). rest_T: if
    set, w t is replaced by a profile that starts and ends at rest over [0, rest_T].
    """

    start: np.ndarray
    amplitude: float
    omega: float
    axes: tuple[int, int] = (0, 1)
    rest_T: float | None = None

    @property
    def m(self) -> int:
        return len(self.start)

    def angle(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """th(t) and th_dot(t): w t, or with rest_T the at-rest profile
        th = w (t - rest_T/(2 pi) sin(2 pi t / rest_T)), th_dot = w (1 - cos(2 pi t / rest_T))."""
        t = np.asarray(t, float)
        if self.rest_T is None:
            return self.omega * t, np.full(t.shape, self.omega)
        c = 2.0 * np.pi / self.rest_T
        return self.omega * (t - np.sin(c * t) / c), self.omega * (1.0 - np.cos(c * t))

    def position(self, t: np.ndarray) -> np.ndarray:
        r = np.tile(np.asarray(self.start, float), (len(t), 1))
        i, j = self.axes
        th, _ = self.angle(t)
        r[:, i] += self.amplitude * (1.0 - np.cos(th))
        r[:, j] += self.amplitude * np.sin(th)
        return r

    def velocity(self, t: np.ndarray) -> np.ndarray:
        r = np.zeros((len(t), self.m))
        i, j = self.axes
        th, th_dot = self.angle(t)
        r[:, i] = self.amplitude * th_dot * np.sin(th)
        r[:, j] = self.amplitude * th_dot * np.cos(th)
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
