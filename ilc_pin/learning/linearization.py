"""The learner's discrete closed-loop dynamics, linearized along a recorded trial.

The plant input is u_k = sat(u_ff_k + u_fb(r_k - g(x_k), v_k)), held over [t_k, t_{k+1}),
and the learner's model steps x_{k+1} = RK4(x_k, u_k) of v_dot = ABA(q, v, u - F v)
(`plant.py`). Along a trial's states x_k and applied inputs u_k:

    dx_{k+1} = A_k dx_k + B_k du_ff_k,     dy_k = C_k dx_k,     C_k = G(x_k)

    A_k = A_k^rk4 + B_k^rk4 D_k K_x(x_k),  B_k = B_k^rk4 D_k P,  K_x = -K_e G(x_k) + [0  K_v]

A^rk4, B^rk4: the RK4 step's Jacobians by the chain rule through its four stages, from
Pinocchio's analytical ABA derivatives at each stage (`Robot.forward_dynamics_derivatives`,
all samples of a stage in one batch); D_k = diag(1 where the input is not clipped, 0 where
it is); P the learner's input gain (identity for a torque channel, the servo's stiffness
when u_ff is a position offset, `channel.py`); K_e, K_v the feedback law's gains on e and v (every feedback law is linear in the
measured signals). Only the learner's model is used, never the plant's.

States are in tangent coordinates dx = (dq, dv), both of size nv: on a continuous joint
(configuration (cos, sin), nq = nv + 1) the configuration update q (+) dq is a rotation
by the angle dq, whose Jacobians are the identity (SO(2) is commutative), so the chain
rule is the same as for revolute joints.

A^rk4, B^rk4 are computed by the compiled loop (`ilc_pin.sim.fast.linearize`, the same formulas
in C++) when it is available and applies (a torque model with nq == nv: no continuous
joint); `_step_jacobians` below is the reference and the fallback.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ilc_pin.errors import IlcError, LinearizationError
from ilc_pin.sim.fast import linearize as fast_linearize
from ilc_pin.sim.feedback import Feedback, NoFeedback, TaskPD
from ilc_pin.trial import Trial
from ilc_pin.learning.base import LearnerModel


@dataclass(frozen=True)
class Linearization:
    """A: (N, 2nv, 2nv); B: (N, 2nv, nv); C: (N+1, 2m, 2nv), C_k = G(x_k) for k = 0..N."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray

    @property
    def N(self) -> int:
        return len(self.A)

    def lifted(self) -> np.ndarray:
        """G_bar with [dy_1; ...; dy_N] = G_bar [du_0; ...; du_{N-1}], shape (N 2m, N nv):
        block (k-1, j) = C_k A_{k-1} ... A_{j+1} B_j for j < k, zero above (causal)."""
        N, nx, nv = self.B.shape
        ny = self.C.shape[1]
        G = np.zeros((N, ny, N, nv))
        X = np.zeros((nx, 0))  # state k+1's response to inputs 0..k, one block per input
        for k in range(N):
            X = np.hstack([self.A[k] @ X, self.B[k]])
            G[k, :, :k + 1] = (self.C[k + 1] @ X).reshape(ny, k + 1, nv)
        return G.reshape(N * ny, N * nv)


def feedback_gains(feedback: Feedback, ny: int, nv: int) -> tuple[np.ndarray, np.ndarray]:
    """(K_e, K_v) with u_fb = K_e e + K_v v, shapes (nv, 2m) and (nv, nv), read off the
    (linear) feedback law by evaluating it on unit vectors."""
    if isinstance(feedback, NoFeedback):
        return np.zeros((nv, ny)), np.zeros((nv, nv))
    zero_e, zero_v = np.zeros(ny), np.zeros(nv)
    K_e = np.column_stack([feedback(e, zero_v) for e in np.eye(ny)])
    K_v = np.column_stack([feedback(zero_e, v) for v in np.eye(nv)])
    return K_e, K_v


class Linearizer:
    """Builds the closed-loop `Linearization` along a trial from the learner's model."""

    def __init__(self, learner: LearnerModel, use_fast: bool = True) -> None:
        robot = learner.robot
        if robot is not None and any(j.nq != j.nv and j.nv != 1 for j in robot.model.joints[1:]):
            raise IlcError(f"linearization needs revolute, prismatic or continuous joints; "
                           f"'{robot.name}' has a joint of several degrees of freedom")
        self.learner = learner
        self.use_fast = use_fast
        self.nv = learner.nv
        fb = learner.feedback or NoFeedback(self.nv)
        self._task_pd = fb if isinstance(fb, TaskPD) else None
        if self._task_pd is None:
            self.K_e, self.K_v = feedback_gains(fb, learner.output.ny, self.nv)

    def __call__(self, trial: Trial) -> Linearization:
        P = self.learner.input_gain
        drive = trial.u_ff if P is None else trial.u_ff @ P.T
        return self.along(trial.q, trial.v, trial.u, drive + trial.u_fb, trial.e[:-1])

    def along(self, q: np.ndarray, v: np.ndarray, u: np.ndarray,
              command: np.ndarray | None = None, e: np.ndarray | None = None) -> Linearization:
        """Linearize at states q, shape (N+1, nq), v, shape (N+1, nv), and applied inputs
        u, shape (N, nv); `command` = u_ff + u_fb before saturation (default u: nothing
        clipped); e: the errors e_0..e_{N-1} the feedback saw, shape (N, 2m) (default 0;
        only the task PD's gains depend on it). Raises LinearizationError if a matrix is
        not finite."""
        with np.errstate(all="ignore"):
            A_rk, B_rk = self._jacobians(q[:-1], v[:-1], u)
            C = np.asarray(self.learner.output.G_all(q, v), float)
            lim = self.learner.u_limit
            free = np.ones_like(u) if lim is None or command is None else (
                np.abs(command) <= lim).astype(float)
            B = B_rk * free[:, None, :]
            A = A_rk + B @ self.feedback_jacobian(q[:-1], C[:-1], e)
            if self.learner.input_gain is not None:  # B of the learned signal: plant B times P
                B = B @ self.learner.input_gain
        for name, M in (("A", A), ("B", B), ("C", C)):
            bad = ~np.isfinite(M).all(axis=tuple(range(1, M.ndim)))
            if bad.any():
                k = int(np.argmax(bad))
                raise LinearizationError(
                    f"linearization along the trial is not finite: {name}_k has non-finite "
                    f"entries at {int(bad.sum())} samples, first k = {k}")
        return Linearization(A, B, C)

    def feedback_jacobian(self, q: np.ndarray, C: np.ndarray,
                          e: np.ndarray | None = None) -> np.ndarray:
        """K_x = d u_fb / dx_k at states q, shape (K, nq), with C_k = G(x_k), (K, 2m, 2nv),
        and the errors e_k the feedback saw, (K, 2m) (task PD only; default 0):
        -K_e C_k + [0  K_v] for the joint-space laws; shape (K, nv, 2nv)."""
        if self._task_pd is not None:
            return self._task_pd_gains(q, C, e)
        K_x = -self.K_e @ C
        K_x[:, :, self.nv:] += self.K_v
        return K_x

    # ---- the RK4 step and its Jacobians --------------------------------------------------
    def _jacobians(self, q: np.ndarray, v: np.ndarray,
                   u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`_step_jacobians`, by the compiled loop where it applies and is available."""
        robot = self.learner.robot
        if (self.use_fast and robot is not None and robot.nq == robot.nv
                and fast_linearize.available()):
            return fast_linearize.step_jacobians(robot.model, q, v, u, robot.damping,
                                                 self.learner.dt, self.learner.substeps)
        return self._step_jacobians(q, v, u)

    def _accel(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, ...]:
        """v_dot and its Jacobians d/dq, d/dv, d/du at K points, (K, nv) and (K, nv, nv)."""
        robot = self.learner.robot
        if robot is None:  # kinematic model (18): v_dot = u
            K, nv = q.shape
            zero = np.zeros((K, nv, nv))
            return u.copy(), zero, zero, np.broadcast_to(np.eye(nv), (K, nv, nv))
        return robot.forward_dynamics_derivatives(q, v, u)

    def _task_pd_gains(self, q: np.ndarray, C: np.ndarray, e: np.ndarray | None,
                       h: float = 1e-6) -> np.ndarray:
        """K_x = d u_fb / dx of the task PD (feedback.py) at every sample:

            u_fb = J(q)^T K e - Kd v + N(q) Kn (q_p - q),   e = r - g(x)
            d u_fb / dx = -J^T K C_k - [0, Kd] + [d/dq (J(q)^T w_k + N(q) Kn (q_p - q)), 0]

        with w_k = K e_k held; the last bracket by central differences in q (2 nv
        Jacobians per sample), J_k the position block of C_k."""
        fb, nv, out = self._task_pd, self.nv, self.learner.output
        m = C.shape[1] // 2
        J = C[:, :m, :nv]
        K_x = -(np.swapaxes(J, 1, 2) @ fb.K) @ C
        K_x[:, :, nv:] -= fb.Kd
        w = np.zeros((len(q), m)) if e is None else e @ fb.K.T
        robot = self.learner.robot

        def law(qk: np.ndarray, wk: np.ndarray) -> np.ndarray:
            Jk = out.position_jacobian(qk)[1]  # type: ignore[attr-defined]
            u = Jk.T @ wk
            if fb.Kn is not None:
                dq = (fb.q_posture - qk if robot is None or robot.euclidean else
                      robot.angles(fb.q_posture, robot.angles(qk)) - robot.angles(qk))
                posture = fb.Kn @ dq
                u += posture - Jk.T @ np.linalg.solve(Jk @ Jk.T, Jk @ posture)
            return u

        steps = h * np.eye(nv)
        for k in range(len(q)):
            qk = np.broadcast_to(q[k], (nv, len(q[k])))
            plus = self._integrate(qk, steps)
            minus = self._integrate(qk, -steps)
            K_x[k, :, :nv] += np.column_stack(
                [(law(plus[i], w[k]) - law(minus[i], w[k])) / (2 * h) for i in range(nv)])
        return K_x

    def _integrate(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        robot = self.learner.robot
        return q + dq if robot is None else robot.integrate(q, dq)

    def _step_jacobians(self, q: np.ndarray, v: np.ndarray,
                        u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """d x_{k+1} / d(x_k, u_k) of one sample, `substeps` RK4 steps of dT / substeps
        (chain rule through the sub-steps, re-simulated from x_k with the learner's model)."""
        n = self.learner.substeps
        A, B, q, v = self._rk4_jacobians(q, v, u, self.learner.dt / n)
        for _ in range(n - 1):
            A_s, B_s, q, v = self._rk4_jacobians(q, v, u, self.learner.dt / n)
            A, B = A_s @ A, A_s @ B + B_s
        return A, B

    def _rk4_jacobians(self, q: np.ndarray, v: np.ndarray, u: np.ndarray,
                       h: float) -> tuple[np.ndarray, ...]:
        """d x_{k+1} / d(x_k, u_k) of one classical RK4 step of length h (same stages as
        TorquePlant), shapes (N, 2nv, 2nv) and (N, 2nv, nv), and the step's end state
        (q, v). Each stage is evaluated for all k at once."""
        N, nv = v.shape
        nz = 3 * nv  # columns: [dq, dv, du]
        eye = np.eye(nz)
        dq0 = np.broadcast_to(eye[:nv], (N, nv, nz))
        dv0 = np.broadcast_to(eye[nv:2 * nv], (N, nv, nz))
        du = eye[2 * nv:]
        qs, vs, dqs, dvs = q, v, dq0, dv0
        sum_q, sum_v = np.zeros((N, nv, nz)), np.zeros((N, nv, nz))
        step_q, step_v = np.zeros((N, nv)), np.zeros((N, nv))
        for c, w in ((0.5, 1.0), (0.5, 2.0), (1.0, 2.0), (None, 1.0)):
            a, a_q, a_v, a_u = self._accel(qs, vs, u)
            dk_q, dk_v = dvs, a_q @ dqs + a_v @ dvs + a_u @ du
            sum_q += w * dk_q
            sum_v += w * dk_v
            step_q += w * vs
            step_v += w * a
            if c is not None:  # next stage: x + c h k_s (q (+) c h v_s on continuous joints)
                qs, vs = self._integrate(q, c * h * vs), v + c * h * a
                dqs, dvs = dq0 + c * h * dk_q, dv0 + c * h * dk_v
        J = np.concatenate([dq0 + (h / 6.0) * sum_q, dv0 + (h / 6.0) * sum_v], axis=1)
        q_end, v_end = self._integrate(q, (h / 6.0) * step_q), v + (h / 6.0) * step_v
        return J[:, :, :2 * nv], J[:, :, 2 * nv:], q_end, v_end
