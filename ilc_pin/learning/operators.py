"""Learning operators L_k (paper section 6), each computed for all samples of a trial at once.

    a:  L_k = [G(x_k) Phi(x_k)]^+          (pseudoinverse; optionally damped, or M frozen)
    b:  L_k = L G(x_k)^+                   (constant L; docs/paper-reading.md, reading 3)
    c:  L_k = [G(x_k) Phi(x_k)]^T Q        (steepest descent)

Phi = dT B(x) from the learner's model, x_k the state measured in the trial.
`gains` returns shape (N, nv, 2m), or (nv, 2m) when the gain is the same at every sample.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from ilc_pin.model.outputs import JointOutput
from ilc_pin.trial import Trial
from ilc_pin.learning.base import LearnerModel


def damped_pinv(A: np.ndarray, damping: float = 0.0) -> np.ndarray:
    """Pseudoinverse of a stack of matrices, shape (..., r, c) -> (..., c, r).

    With damping lambda > 0 each singular value s is inverted as s / (s^2 + lambda^2)
    (damped least squares), which stays bounded near singular configurations.
    """
    if damping <= 0.0:
        return np.linalg.pinv(A)
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    s_inv = s / (s * s + damping * damping)
    return np.swapaxes(Vt, -1, -2) @ (s_inv[..., :, None] * np.swapaxes(U, -1, -2))


class Operator(ABC):
    """A learning operator: the gain matrices L_k along a trial."""

    name: str

    def __init__(self, learner: LearnerModel) -> None:
        self.learner = learner

    @abstractmethod
    def gains(self, trial: Trial) -> np.ndarray:
        """L_k for k = 0..N-1 at the trial's states, shape (N, nv, 2m) or (nv, 2m)."""

    def _states(self, trial: Trial) -> tuple[np.ndarray, np.ndarray]:
        return trial.q[:-1], trial.v[:-1]


class Pseudoinverse(Operator):
    """Operator a: L_k = [G Phi]^+ (Newton's method, eq. 15).

    constant_inertia: M frozen at M(q(0)) of the trial (the paper's variant of 1.a).
    damping: damped pseudoinverse factor lambda (0 = exact Moore-Penrose).
    """

    name = "a"

    def __init__(self, learner: LearnerModel, constant_inertia: bool = False,
                 damping: float = 0.0) -> None:
        super().__init__(learner)
        self.constant_inertia = constant_inertia
        self.damping = damping

    def gains(self, trial: Trial) -> np.ndarray:
        q, v = self._states(trial)
        B2 = None
        if self.constant_inertia:
            B2 = np.broadcast_to(self.learner.B2_all(q[:1])[0], (len(q),) + (self.learner.nv,) * 2)
        return damped_pinv(self.learner.GPhi_all(q, v, B2), self.damping)


class ConstantGain(Operator):
    """Operator b: L_k = L G(x_k)^+ with a constant L, shape (nv, 2 nv); in joint space
    (G = I) simply L."""

    name = "b"

    def __init__(self, learner: LearnerModel, L: np.ndarray, damping: float = 0.0) -> None:
        super().__init__(learner)
        self.L = np.asarray(L, float)
        self.damping = damping

    def gains(self, trial: Trial) -> np.ndarray:
        if isinstance(self.learner.output, JointOutput):
            return self.L
        q, v = self._states(trial)
        return self.L @ damped_pinv(self.learner.output.G_all(q, v), self.damping)


class SteepestDescent(Operator):
    """Operator c: L_k = [G Phi]^T Q, Q of shape (2m, 2m) (the gradient of eq. 12-13)."""

    name = "c"

    def __init__(self, learner: LearnerModel, Q: np.ndarray) -> None:
        super().__init__(learner)
        self.Q = np.asarray(Q, float)

    def gains(self, trial: Trial) -> np.ndarray:
        q, v = self._states(trial)
        return np.swapaxes(self.learner.GPhi_all(q, v), -1, -2) @ self.Q
