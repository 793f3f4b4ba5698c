"""Feedback laws u_fb(e, y) evaluated at every sample; the plant input is u = u_ff + u_fb.

Each law is linear in the measured signals and is evaluated in the per-sample loop, so it
is kept to one matrix-vector product.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np


class Feedback(ABC):
    """A feedback law: joint torque (or acceleration) from the output error e = r - y."""

    @abstractmethod
    def __call__(self, e: np.ndarray, v: np.ndarray) -> np.ndarray:
        """u_fb for output error e, shape (2 m,), and joint velocity v, shape (nv,);
        returns shape (nv,)."""

    def linear(self) -> tuple[np.ndarray, str] | None:
        """(K, on) when u_fb = K e (on == "e") or u_fb = K v (on == "v"); None for a law
        of another form. Lets a compiled loop evaluate the law without calling it."""
        return None


class NoFeedback(Feedback):
    """u_fb = 0 (paper Example 1A: pure feedforward)."""

    def __init__(self, nv: int) -> None:
        self._zero = np.zeros(nv)

    def __call__(self, e: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self._zero

    def linear(self) -> tuple[np.ndarray, str]:
        return np.zeros((len(self._zero), len(self._zero))), "v"


class PD(Feedback):
    """u_fb = Kp e1 + Kv e2 (paper Example 1B); Kp, Kv of shape (nv, m)."""

    def __init__(self, Kp: np.ndarray, Kv: np.ndarray) -> None:
        self.K = np.hstack([np.atleast_2d(Kp), np.atleast_2d(Kv)])

    def __call__(self, e: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self.K @ e

    def linear(self) -> tuple[np.ndarray, str]:
        return self.K, "e"


class VelocityDamping(Feedback):
    """u_fb = -Kv q_dot (paper section 5.3); Kv shape (nv, nv)."""

    def __init__(self, Kv: np.ndarray) -> None:
        self.K = -np.atleast_2d(Kv)

    def __call__(self, e: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self.K @ v

    def linear(self) -> tuple[np.ndarray, str]:
        return self.K, "v"

class TaskPD(Feedback):
    """Task-space PD for task outputs:

        u_fb = J^T (Kp e1 + Kv e2) - Kd q_dot + N Kn (q_posture - q),  N = I - J^T (J J^T)^-1 J

    Kp, Kv (m, m); Kd (nv, nv) joint damping; Kn (nv, nv) a posture stiffness acting only in
    the null space of J, which keeps a redundant arm from drifting (e.g. sagging under
    gravity) while it tracks. J and q are those the output map used for this sample
    (`output.last_J`, `output.last_q`), so the law costs no extra kinematics.
    """

    def __init__(self, output: object, Kp: np.ndarray, Kv: np.ndarray, Kd: np.ndarray,
                 Kn: np.ndarray | None = None, q_posture: np.ndarray | None = None) -> None:
        self.output = output
        self.K = np.hstack([np.atleast_2d(Kp), np.atleast_2d(Kv)])
        self.Kd = np.atleast_2d(Kd)
        self.Kn = None if Kn is None or not np.any(Kn) else np.atleast_2d(Kn)
        self.q_posture = q_posture

    def __call__(self, e: np.ndarray, v: np.ndarray) -> np.ndarray:
        J = self.output.last_J  # type: ignore[attr-defined]
        u = J.T @ (self.K @ e) - self.Kd @ v
        if self.Kn is not None:
            q = self.output.last_q  # type: ignore[attr-defined]
            if len(q) == len(self.Kn):
                dq = self.q_posture - q
            else:  # continuous joints: the angle difference, nv values
                import pinocchio as pin

                dq = pin.difference(self.output.robot.model, q, self.q_posture)  # type: ignore[attr-defined]
            posture = self.Kn @ dq
            u += posture - J.T @ np.linalg.solve(J @ J.T, J @ posture)
        return u
