"""Gradient ILC with the model's adjoint: one steepest-descent step of the predicted error.

On the linearization of `linearization.py` (dy = G_bar du, lifted), the next error
e^{i+1} = e^i - G_bar du has the cost ||e^{i+1}||_Q^2, whose gradient at du = 0 is
-2 G_bar^T Q e^i. The update steps along it,

    du = (step / ||G_bar||_Q^2) G_bar^T Q e,    ||G_bar||_Q^2 = lambda_max(G_bar^T Q G_bar),

which lowers the linear model's cost for 0 < step < 2 (monotone convergence on the model).
G_bar^T w is the adjoint sweep (`adjoint`, O(N nx^2), never the lifted matrix):

    lambda_N = C_N^T w_N,  g_{k-1} = B_{k-1}^T lambda_k,  lambda_k = C_k^T w_k + A_k^T lambda_{k+1}

and the norm comes from a power iteration on G_bar^T Q G_bar (forward and adjoint sweeps),
computed once per linearization (once for `linearize: prediction`).
"""

from __future__ import annotations

import numpy as np

from ilc_pin.errors import LinearizationError
from ilc_pin.learning.base import LearnerModel, Update
from ilc_pin.learning.linearization import Linearization, Linearizer
from ilc_pin.trial import Trial

#: power-iteration steps for ||G_bar||_Q^2, and the relative change that ends them early
POWER_STEPS, POWER_TOL = 200, 1e-9


def forward(lin: Linearization, du: np.ndarray) -> np.ndarray:
    """dy_1..dy_N = G_bar du, shape (N, 2m), for du of shape (N, nv)."""
    dx, out = np.zeros(lin.A.shape[1]), np.empty((lin.N, lin.C.shape[1]))
    for k in range(lin.N):
        dx = lin.A[k] @ dx + lin.B[k] @ du[k]
        out[k] = lin.C[k + 1] @ dx
    return out


def adjoint(lin: Linearization, w: np.ndarray) -> np.ndarray:
    """G_bar^T w, shape (N, nv), for w = w_1..w_N of shape (N, 2m)."""
    N = lin.N
    g = np.empty((N, lin.B.shape[2]))
    lam = lin.C[N].T @ w[N - 1]
    for k in range(N, 0, -1):
        g[k - 1] = lin.B[k - 1].T @ lam
        if k > 1:
            lam = lin.C[k - 1].T @ w[k - 2] + lin.A[k - 1].T @ lam
    return g


def norm_squared(lin: Linearization, Q: np.ndarray, seed: int = 0) -> float:
    """lambda_max(G_bar^T Q G_bar) by power iteration (seeded start)."""
    x = np.random.default_rng(seed).normal(size=(lin.N, lin.B.shape[2]))
    x /= np.linalg.norm(x)
    value = 0.0
    for _ in range(POWER_STEPS):
        y = adjoint(lin, forward(lin, x) @ Q.T)
        new = float(np.linalg.norm(y))
        if new == 0.0:
            return 0.0
        x = y / new
        if abs(new - value) <= POWER_TOL * new:
            return new
        value = new
    return value


class AdjointGradient(Update):
    """Gradient ILC (module docstring). Q: (2m, 2m) positive semidefinite weight on e_k;
    step: the fraction of 1 / ||G_bar||_Q^2 taken (0 < step < 2). Linearized along each
    trial, or once along a frozen trial (`freeze`, as `NormOptimal`)."""

    def __init__(self, learner: LearnerModel, Q: np.ndarray, step: float = 1.0) -> None:
        self.learner, self.Q, self.step = learner, np.asarray(Q, float), float(step)
        self.linearize = Linearizer(learner)
        self.frozen: Linearization | None = None
        self.norm2: float | None = None  # the frozen linearization's ||G_bar||_Q^2
        self.gains = None  # no Riccati gains (what a linearization cache would store)
        self.unusable: str | None = None

    def freeze(self, lin: Linearization, gains: None = None) -> None:
        """Linearize along `lin` from now on (its norm computed here)."""
        self.frozen = lin
        self.norm2 = norm_squared(lin, self.Q)

    def cannot_freeze(self, reason: str) -> None:
        self.unusable = reason

    def delta(self, trial: Trial) -> np.ndarray:
        if self.unusable is not None:
            raise LinearizationError(self.unusable)
        lin = self.frozen if self.frozen is not None else self.linearize(trial)
        norm2 = self.norm2 if self.frozen is not None else norm_squared(lin, self.Q)
        if not norm2 or not np.isfinite(norm2):
            raise LinearizationError("the linearization's input-output map is zero or not "
                                     "finite; gradient ILC has no direction to step in")
        return (self.step / norm2) * adjoint(lin, trial.e[1:] @ self.Q.T)  # type: ignore[operator]
