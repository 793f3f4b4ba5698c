"""Norm-optimal ILC on the closed-loop linearization along a trajectory.

With the error predicted by the linearization, e^{i+1}_k = e^i_k - C_k dx_k (k = 1..N),
dx_{k+1} = A_k dx_k + B_k du_k, dx_0 = 0, the update du = u^{i+1} - u^i minimises

    sum_{k=1}^{N} ||e^{i+1}_k||_Q^2 + sum_{k=0}^{N-1} ||du_k||_R^2 + ||u^i_k + du_k||_S^2

Two solvers give the same minimiser: `solve_lifted` (dense normal equations on the lifted
G_bar, O(N^3): the oracle) and `solve_riccati` (backward Riccati recursion of the
equivalent finite-horizon LQ problem, O(N): the default; compiled in `ilc_pin.sim.fast` when
available, `riccati_python` the reference). The recursion splits into the gains (P_k, K_k
and the Cholesky factor of H_k: they depend only on the linearization and the weights,
`riccati_gains`) and their application to one trial's error (`riccati_apply`,
O(N nx (nx + nv))).

Where it is linearized (`linearize`): along the last trial (`last_trial`, exact: the
linearization and the gains are recomputed every update, 4N ABA derivatives), or once
along the learner's own prediction of the first trial (`prediction`: the learner's model
run with the initial feedforward, `prediction.model_runner`; the linearization and the
gains are computed when the update is built, each update is only `riccati_apply`). With
a frozen linearization the saturation mask D_k is that of the prediction.

Input limits: the new feedforward is projected onto the box |u_ff| <= u_limit (clipped),
the plant saturates the total input anyway and the linearization has zero input gain
where it did.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ilc_pin.errors import LinearizationError
from ilc_pin.sim.fast import linearize as fast_linearize
from ilc_pin.trial import Trial
from ilc_pin.sim.rollout import TrialRunner
from ilc_pin.learning.base import LearnerModel, Update
from ilc_pin.learning.linearization import Linearization, Linearizer
from ilc_pin.learning.prediction import model_runner


def _normal_equations(lin: Linearization, Q: np.ndarray, R: np.ndarray,
                      S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H, Q_bar G_bar) with H = G_bar^T Q_bar G_bar + I (x) (R + S), Q_bar = I (x) Q."""
    G = lin.lifted()
    N, nv = lin.N, lin.B.shape[2]
    QG = np.einsum("ij,kjl->kil", Q, G.reshape(N, -1, N * nv)).reshape(G.shape)
    return G.T @ QG + np.kron(np.eye(N), R + S), QG


def solve_lifted(lin: Linearization, e: np.ndarray, u: np.ndarray, Q: np.ndarray,
                 R: np.ndarray, S: np.ndarray) -> np.ndarray:
    """du from the dense normal equations (G^T Q G + R + S) du = G^T Q e - S u.
    e: errors e_1..e_N, shape (N, 2m); u: current feedforward, shape (N, nv)."""
    H, QG = _normal_equations(lin, Q, R, S)
    return np.linalg.solve(H, QG.T @ e.ravel() - (u @ S.T).ravel()).reshape(u.shape)


def lifted_gain(lin: Linearization, Q: np.ndarray, R: np.ndarray, S: np.ndarray) -> np.ndarray:
    """The linear part of `solve_lifted`: du = L e_{1..N} (+ a term in u), shape (N nv, N 2m)."""
    H, QG = _normal_equations(lin, Q, R, S)
    return np.linalg.solve(H, QG.T)


def solve_riccati(lin: Linearization, e: np.ndarray, u: np.ndarray, Q: np.ndarray,
                  R: np.ndarray, S: np.ndarray, use_fast: bool = True) -> np.ndarray:
    """`riccati_python`, by the compiled sweep (`ilc_pin.sim.fast.linearize`) when available."""
    if use_fast and fast_linearize.available():
        return fast_linearize.riccati(lin.A, lin.B, lin.C, Q, R, S, e, u)
    return riccati_python(lin, e, u, Q, R, S)


def riccati_python(lin: Linearization, e: np.ndarray, u: np.ndarray, Q: np.ndarray,
                   R: np.ndarray, S: np.ndarray) -> np.ndarray:
    """The same du as `solve_lifted` by dynamic programming (the reference of the compiled
    sweep): V_k(dx) = dx^T P_k dx + 2 s_k^T dx + const,

        H_k = R + S + B_k^T P_{k+1} B_k,   [K_k | k_k] = H_k^-1 [B_k^T P_{k+1} A_k | b_k],
        b_k = B_k^T s_{k+1} + S u_k,       du_k = -K_k dx_k - k_k,
        P_k = C_k^T Q C_k + A_k^T P_{k+1} A_k - (B_k^T P_{k+1} A_k)^T K_k,
        s_k = -C_k^T Q e_k + A_k^T s_{k+1} - K_k^T b_k,   P_N = C_N^T Q C_N, s_N = -C_N^T Q e_N

    then a forward pass from dx_0 = 0. Cost linear in N."""
    A, B, C = lin.A, lin.B, lin.C
    N, nx, nv = B.shape
    CtQ = np.swapaxes(C[1:], 1, 2) @ Q  # index k-1 holds C_k^T Q
    CtQC = CtQ @ C[1:]
    c = -np.einsum("kij,kj->ki", CtQ, e)
    w = u @ S.T
    RS = R + S
    gains = np.empty((N, nv, nx + 1))
    P, s = CtQC[-1], c[-1]
    for k in range(N - 1, -1, -1):
        Ak, Bk = A[k], B[k]
        PB = P @ Bk
        BtPA = PB.T @ Ak
        b = Bk.T @ s + w[k]
        Kk = np.linalg.solve(RS + Bk.T @ PB, np.column_stack([BtPA, b]))
        gains[k] = Kk
        if k:
            P = CtQC[k - 1] + Ak.T @ P @ Ak - BtPA.T @ Kk[:, :nx]
            P = 0.5 * (P + P.T)
            s = c[k - 1] + Ak.T @ s - Kk[:, :nx].T @ b
    du = np.empty((N, nv))
    dx = np.zeros(nx)
    for k in range(N):
        du[k] = -gains[k, :, :nx] @ dx - gains[k, :, nx]
        dx = A[k] @ dx + B[k] @ du[k]
    return du


@dataclass(frozen=True)
class RiccatiGains:
    """The trial-independent part of the Riccati sweep on one linearization:
    K: feedback gains K_k = H_k^-1 B_k^T P_{k+1} A_k, shape (N, nv, nx);
    L: lower Cholesky factors of H_k = R + S + B_k^T P_{k+1} B_k = L_k L_k^T, (N, nv, nv)."""

    K: np.ndarray
    L: np.ndarray


def riccati_gains(lin: Linearization, Q: np.ndarray, R: np.ndarray, S: np.ndarray,
                  use_fast: bool = True) -> RiccatiGains:
    """`riccati_gains_python`, compiled (`ilc_pin.sim.fast.linearize`) when available."""
    if use_fast and fast_linearize.available():
        return RiccatiGains(*fast_linearize.riccati_gains(lin.A, lin.B, lin.C, Q, R, S))
    return riccati_gains_python(lin, Q, R, S)


def riccati_apply(lin: Linearization, gains: RiccatiGains, e: np.ndarray, u: np.ndarray,
                  Q: np.ndarray, S: np.ndarray, use_fast: bool = True) -> np.ndarray:
    """`riccati_apply_python`, compiled (`ilc_pin.sim.fast.linearize`) when available."""
    if use_fast and fast_linearize.available():
        return fast_linearize.riccati_apply(lin.A, lin.B, lin.C, Q, S, gains.K, gains.L, e, u)
    return riccati_apply_python(lin, gains, e, u, Q, S)


def riccati_gains_python(lin: Linearization, Q: np.ndarray, R: np.ndarray,
                         S: np.ndarray) -> RiccatiGains:
    """The gains of `riccati_python`, with H_k = L_k L_k^T and W_k = L_k^-1 B_k^T P_{k+1} A_k:

        K_k = L_k^-T W_k,   P_k = C_k^T Q C_k + A_k^T P_{k+1} A_k - W_k^T W_k,   P_N = C_N^T Q C_N

    (W_k^T W_k = (B_k^T P_{k+1} A_k)^T K_k). Depends on the linearization and the weights
    only; O(N nx^3). The reference of the compiled sweep."""
    A, B, C = lin.A, lin.B, lin.C
    N, nx, nv = B.shape
    RS = R + S
    K, L = np.empty((N, nv, nx)), np.empty((N, nv, nv))
    P = C[N].T @ Q @ C[N]
    for k in range(N - 1, -1, -1):
        PB = P @ B[k]
        L[k] = np.linalg.cholesky(RS + B[k].T @ PB)
        W = np.linalg.solve(L[k], PB.T @ A[k])
        K[k] = np.linalg.solve(L[k].T, W)
        if k:
            P = C[k].T @ Q @ C[k] + (A[k].T @ P) @ A[k] - W.T @ W
            P = 0.5 * (P + P.T)
    return RiccatiGains(K, L)


def riccati_apply_python(lin: Linearization, gains: RiccatiGains, e: np.ndarray,
                         u: np.ndarray, Q: np.ndarray, S: np.ndarray) -> np.ndarray:
    """du, shape (N, nv), from the gains of `riccati_gains_python`, the errors
    e = e_1..e_N, shape (N, 2m), and the current feedforward u, shape (N, nv): the affine
    sweep and the forward pass of `riccati_python`,

        b_k = B_k^T s_{k+1} + S u_k,   k_k = H_k^-1 b_k,
        s_k = -C_k^T Q e_k + A_k^T s_{k+1} - K_k^T b_k,   s_N = -C_N^T Q e_N,
        du_k = -K_k dx_k - k_k,   dx_{k+1} = A_k dx_k + B_k du_k,   dx_0 = 0.

    O(N nx (nx + nv)). The reference of the compiled sweep."""
    A, B, C = lin.A, lin.B, lin.C
    K, L = gains.K, gains.L
    N, nx, nv = B.shape
    k_ff = np.empty((N, nv))
    s = -C[N].T @ (Q @ e[N - 1])
    for k in range(N - 1, -1, -1):
        b = B[k].T @ s + S @ u[k]
        k_ff[k] = np.linalg.solve(L[k].T, np.linalg.solve(L[k], b))
        if k:
            s = -C[k].T @ (Q @ e[k - 1]) + A[k].T @ s - K[k].T @ b
    du = np.empty((N, nv))
    dx = np.zeros(nx)
    for k in range(N):
        du[k] = -k_ff[k] - K[k] @ dx
        dx = A[k] @ dx + B[k] @ du[k]
    return du


SOLVERS = {"riccati": solve_riccati, "lifted": solve_lifted}
LINEARIZE = ("last_trial", "prediction")


class NormOptimal(Update):
    """Norm-optimal ILC update. Q: (2m, 2m) positive semidefinite weight on e_k [per sample];
    R: (nv, nv) positive definite weight on du_k; S: (nv, nv) positive semidefinite weight
    on u_k (0: none). solver: "riccati" (default) or "lifted".

    along: None to linearize along each trial (`last_trial`), or the trial to linearize
    along once (`prediction`: the learner's predicted first trial, `predicted_trial`); then
    the linearization and, for the Riccati solver, its gains are computed here and every
    update only applies them. Raises LinearizationError if that linearization is not
    finite."""

    def __init__(self, learner: LearnerModel, Q: np.ndarray, R: np.ndarray,
                 S: np.ndarray | None = None, solver: str = "riccati",
                 along: Trial | None = None) -> None:
        self.learner = learner
        self.Q, self.R = np.asarray(Q, float), np.asarray(R, float)
        self.S = np.zeros_like(self.R) if S is None else np.asarray(S, float)
        self.solver = solver
        self.solve = SOLVERS[solver]
        self.linearize = Linearizer(learner)
        self.frozen: Linearization | None = None
        self.gains: RiccatiGains | None = None
        self.unusable: str | None = None
        if along is not None:
            self.freeze(self.linearize(along))

    def freeze(self, lin: Linearization, gains: RiccatiGains | None = None) -> None:
        """Linearize along `lin` from now on (and its Riccati gains, computed if None)."""
        self.frozen = lin
        if self.solver == "riccati":
            self.gains = riccati_gains(lin, self.Q, self.R, self.S) if gains is None else gains

    def cannot_freeze(self, reason: str) -> None:
        """No linearization to freeze (the prediction diverged): every update raises
        LinearizationError(reason), which stops a learning loop cleanly after its trials."""
        self.unusable = reason

    def delta(self, trial: Trial) -> np.ndarray:
        if self.unusable is not None:
            raise LinearizationError(self.unusable)
        e, u = trial.e[1:], trial.u_ff
        if self.gains is not None:
            du = riccati_apply(self.frozen, self.gains, e, u, self.Q, self.S)  # type: ignore[arg-type]
        else:
            lin = self.frozen if self.frozen is not None else self.linearize(trial)
            du = self.solve(lin, e, u, self.Q, self.R, self.S)
        lim = self.learner.u_limit
        if lim is None or self.learner.input_gain is not None:  # a limit on torque, not u_ff
            return du
        return np.clip(trial.u_ff + du, -lim, lim) - trial.u_ff

    def lifted_gain(self, trial: Trial) -> np.ndarray:
        """du = L [e_1; ...; e_N] + (terms in u_ff), L of shape (N nv, N 2m)."""
        if self.unusable is not None:
            raise LinearizationError(self.unusable)
        lin = self.frozen if self.frozen is not None else self.linearize(trial)
        return lifted_gain(lin, self.Q, self.R, self.S)


def predicted_trial(learner: LearnerModel, runner: TrialRunner, u_ff: np.ndarray,
                    state_limit: float, learn: Update | None = None,
                    updates: int = 0) -> Trial:
    """The learner's model's trial with feedforward u_ff, shape (N, nv), on `runner`'s grid,
    reference and start state (`prediction.model_runner`); with `learn` and updates > 0,
    the model's trial after up to that many updates by `learn` (an exact `NormOptimal`,
    which linearizes along each model trial) learned on the model itself from u_ff. An
    update that does not lower the model's J (or fails) ends that learning: the last trial
    that improved is returned, so updates never give a worse trial than the first. Raises
    LinearizationError if the model diverges with u_ff (nothing to linearize along)."""
    model = model_runner(learner, runner, state_limit)
    trial = model.run(0, u_ff)
    if trial.diverged:
        raise LinearizationError(
            "the learner's model diverges with the initial feedforward, so there is no "
            "predicted trial to linearize along; use `linearize: last_trial`, or make the "
            "learner's closed loop stable (feedback gains, learning.initial_u_ff)")
    for i in range(updates if learn is not None else 0):
        try:
            with np.errstate(all="ignore"):
                new = model.run(i + 1, trial.u_ff + learn.delta(trial))  # type: ignore[union-attr]
        except (LinearizationError, np.linalg.LinAlgError):
            break
        if new.diverged or not new.J < trial.J:
            break
        trial = new
    return trial
