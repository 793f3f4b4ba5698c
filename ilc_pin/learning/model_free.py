"""Model-free gradient ILC (Huo et al., as ModelFreeILC of IterativeLearningControl2.jl):
the gradient of the tracking cost is measured on the plant with a probe trial, no model.

For the plant linearised around the learned signal u (lifted, dy = G du, G lower block
triangular: du_k moves y_{k+1}..y_N), the cost ||e1||_Q^2 (Q = diag(weights), the
position error e1 = r1 - y1 at samples 1..N) has the gradient -2 G^T Q e1. With R the
time reversal (row k -> N-1-k), a causal time-invariant G has R G R = G^T (its Markov
parameters on the other side of the diagonal), so G^T w is the time-reversed response to
the time-reversed w:

    probe  u_p = b + S R w,        w = Q e1 (N, m),  S = diag(probe_scale) (nv = m)
    dy     = y1(probe) - y1(b)  ~  G S R w
    g      = R dy               ~  (G S)^T w = S G^T w     (exact for a time-invariant G)
    du     = (step / rho) S g,  rho = ||dy||_Q^2 / ||w||^2 of the first probe of the run

b, the baseline, is the learning trial's own signal u (`baseline: trial`, one probe per
update: the trial itself is the reference response, which needs a repeatable plant) or
its time-mean (`baseline: mean`, Huo et al.: two probes, the mean and the mean plus S R w).
S maps each output's error to its joint's input (so the output must be joint-space,
m = nv) and preconditions the step: in the coordinates v = S^-1 u the step is the
gradient step on G S, and rho is the Rayleigh quotient of (G S)^T Q (G S) along the
first probe, a measured stand-in for ||G S||^2 (the model-based law divides by the
largest eigenvalue, `gradient.py`). With S = the joint stiffness each joint's input is
scaled to move its output by about its error, so the joints learn at similar rates.

Only the position error enters (J is the position error's mean square); a weight on
velocities would need a probe per weighted part. Along a trajectory the plant is time
varying and R G R differs from G^T by how much the closed loop changes between t and
T - t (measured in tests/test_model_free.py and docs/guide/learning-laws.md).
"""

from __future__ import annotations

import numpy as np

from ilc_pin.errors import LinearizationError
from ilc_pin.learning.base import ProbingUpdate
from ilc_pin.trial import Trial

BASELINES = ("trial", "mean")


class ModelFreeGradient(ProbingUpdate):
    """Model-free gradient ILC (module docstring). scale: S, shape (nv,) [input units per
    output unit, e.g. N m/rad]; weights: Q's diagonal, shape (m,); step > 0: the fraction
    of 1 / rho taken; baseline: "trial" or "mean"."""

    def __init__(self, scale: np.ndarray, weights: np.ndarray, step: float = 1.0,
                 baseline: str = "trial") -> None:
        if baseline not in BASELINES:
            raise ValueError(f"baseline {baseline!r} is not one of {BASELINES}")
        self.scale = np.asarray(scale, float)
        self.weights = np.asarray(weights, float)
        self.step, self.baseline = float(step), baseline
        self.probes = 1 if baseline == "trial" else 2
        self.rho: float | None = None  # set from the first learning trial's probes

    def _w(self, trial: Trial) -> np.ndarray:
        return trial.e[1:, :len(self.weights)] * self.weights

    def _base(self, trial: Trial) -> np.ndarray:
        u = trial.u_ff
        return u.copy() if self.baseline == "trial" else np.broadcast_to(
            u.mean(axis=0), u.shape).copy()

    def probe_input(self, trial: Trial, probes: list[Trial]) -> np.ndarray:
        if self.baseline == "mean" and not probes:
            return self._base(trial)
        return self._base(trial) + self._w(trial)[::-1] * self.scale

    def response(self, trial: Trial, probes: list[Trial]) -> tuple[np.ndarray, np.ndarray]:
        """(w = Q e1 of the trial, dy = y1(perturbed probe) - y1(baseline)), each (N, m)."""
        if len(probes) != self.probes:
            raise ValueError(f"expected {self.probes} probe trials, got {len(probes)}")
        base = trial if self.baseline == "trial" else probes[0]
        m = len(self.weights)
        return self._w(trial), probes[-1].y[1:, :m] - base.y[1:, :m]

    def gradient(self, trial: Trial, probes: list[Trial]) -> np.ndarray:
        """The probes' estimate of G^T Q e1, shape (N, nv): S^-1 R dy (the model-based
        `gradient.adjoint` on [Q e1, 0] for a time-invariant plant)."""
        return self.response(trial, probes)[1][::-1] / self.scale

    def curvature(self, trial: Trial, probes: list[Trial]) -> float:
        """||dy||_Q^2 / ||w||^2: the Rayleigh quotient of (G S)^T Q (G S) along R w."""
        w, dy = self.response(trial, probes)
        den = float(np.sum(w ** 2))
        return float(np.sum(self.weights * dy ** 2)) / den if den > 0 else 0.0

    def observe(self, trial: Trial, probes: list[Trial]) -> None:
        if self.rho is None:
            rho = self.curvature(trial, probes)
            if rho > 0 and np.isfinite(rho):
                self.rho = rho

    def delta_probed(self, trial: Trial, probes: list[Trial]) -> np.ndarray:
        w, dy = self.response(trial, probes)
        if not np.any(w):
            return np.zeros_like(trial.u_ff)
        self.observe(trial, probes)
        if self.rho is None:
            raise LinearizationError(
                "the probe trial's response equals the learning trial's (or is not finite): "
                "the plant did not respond to the probe, so model-free ILC has no gradient; "
                "raise probe_scale, or check that the command reaches the robot")
        return (self.step / self.rho) * self.scale * dy[::-1]
