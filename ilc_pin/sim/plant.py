"""Simulated plants: x_{k+1} = psi(x_k) + Phi(x_k) u_k (paper eq. 9), the input held constant
over each sample interval (zero-order hold) and the continuous dynamics integrated by one
classical RK4 step of length dT.

A plant owns its own `Robot` (never the learner's) and its own Pinocchio data: the learner
never reads the plant's parameters.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
import pinocchio as pin

from ilc_pin.model.robot import Robot


class Plant(ABC):
    """A discrete-time plant with state x = (q, v) and input u, shape (nv,)."""

    dt: float

    @abstractmethod
    def step(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One RK4 step of length dt with u held constant; returns (q_next, v_next)."""

    @abstractmethod
    def B_block(self, q: np.ndarray) -> np.ndarray:
        """The lower block of B(x) = [0; B2(q)] of the plant's input map, shape (nv, nv)."""


class TorquePlant(Plant):
    """Rigid-body plant M(q) v_dot + n(q, v) = u, u a joint torque [N m] (paper eq. 1).

    Forward dynamics by ABA with the URDF viscous friction F v subtracted from u; each
    sample is `substeps` RK4 steps (1 unless the friction is stiff at dt).
    """

    def __init__(self, robot: Robot, dt: float, substeps: int = 1) -> None:
        self.robot = robot
        self.dt = float(dt)
        self.substeps = int(substeps)
        self._model = robot.model
        self._data = robot.model.createData()
        self._F = robot.damping
        self._euclidean = robot.nq == robot.nv

    def accel(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        """v_dot = ABA(q, v, u - F v), shape (nv,) [rad/s^2]."""
        return pin.aba(self._model, self._data, q, v, u - self._F * v)

    def step(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One sample: `substeps` RK4 steps of length dt / substeps, u held (stiff URDF
        friction needs several, see `gains.substeps`)."""
        if self.substeps == 1:
            return self._rk4(q, v, u, self.dt)
        h = self.dt / self.substeps
        for _ in range(self.substeps):
            q, v = self._rk4(q, v, u, h)
        return q, v

    def _rk4(self, q: np.ndarray, v: np.ndarray, u: np.ndarray,
             h: float) -> tuple[np.ndarray, np.ndarray]:
        if not self._euclidean:
            return _rk4_manifold(self._model, self.accel, q, v, u, h)
        # Classical RK4 on x = (q, v) with q_dot = v, written with the stage velocities
        # eliminated (v_s = v + c h a_{s-1}); fewer vector operations per step than the
        # textbook form, same arithmetic result up to rounding.
        h2 = 0.5 * h
        aba, model, data, F = pin.aba, self._model, self._data, self._F
        a1 = aba(model, data, q, v, u - F * v)
        v2 = v + h2 * a1
        q2 = q + h2 * v
        a2 = aba(model, data, q2, v2, u - F * v2)
        v3 = v + h2 * a2
        a3 = aba(model, data, q2 + (h2 * h2) * a1, v3, u - F * v3)
        v4 = v + h * a3
        a4 = aba(model, data, q + h * v3, v4, u - F * v4)
        q_next = q + h * v + (h * h / 6.0) * (a1 + a2 + a3)
        v_next = v + (h / 6.0) * (a1 + a4 + 2.0 * (a2 + a3))
        return q_next, v_next

    def B_block(self, q: np.ndarray) -> np.ndarray:
        return np.linalg.inv(self.robot.M(q))


class KinematicPlant(Plant):
    """The paper's kinematic model (18): q_dot = v, v_dot = -D v + u, u a joint
    acceleration [rad/s^2]; D = 0 gives the undamped model. Exact RK4 of a linear system."""

    def __init__(self, nv: int, dt: float, damping: np.ndarray) -> None:
        self.dt = float(dt)
        self.nv = nv
        self.D = np.asarray(damping, float)

    def accel(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        return u - self.D * v

    def step(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h = self.dt
        h2 = 0.5 * h
        a1 = u - self.D * v
        v2 = v + h2 * a1
        a2 = u - self.D * v2
        v3 = v + h2 * a2
        a3 = u - self.D * v3
        v4 = v + h * a3
        a4 = u - self.D * v4
        q_next = q + h * v + (h * h / 6.0) * (a1 + a2 + a3)
        v_next = v + (h / 6.0) * (a1 + a4 + 2.0 * (a2 + a3))
        return q_next, v_next

    def B_block(self, q: np.ndarray) -> np.ndarray:
        return np.eye(self.nv)


def _rk4_manifold(model: pin.Model, accel, q: np.ndarray, v: np.ndarray, u: np.ndarray,
                  h: float) -> tuple[np.ndarray, np.ndarray]:
    """Textbook RK4 for models whose configuration is not a vector space (nq != nv):
    configuration increments are tangent vectors applied with `pin.integrate`."""
    def stage(dq: np.ndarray, dv: np.ndarray, c: float) -> tuple[np.ndarray, np.ndarray]:
        vs = v + c * dv
        return vs, accel(pin.integrate(model, q, c * dq), vs, u)

    k1q, k1v = v, accel(q, v, u)
    k2q, k2v = stage(k1q, k1v, 0.5 * h)
    k3q, k3v = stage(k2q, k2v, 0.5 * h)
    k4q, k4v = stage(k3q, k3v, h)
    dq = (h / 6.0) * (k1q + 2.0 * (k2q + k3q) + k4q)
    return pin.integrate(model, q, dq), v + (h / 6.0) * (k1v + 2.0 * (k2v + k3v) + k4v)
