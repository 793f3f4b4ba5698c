"""Gains from the model: `auto` PD gains, norm-optimal weights and plant sub-steps.

A config that says `auto` needs no number a newcomer cannot know:

* PD gains place the closed loop linearised at q0 at a critically damped natural
  frequency w_b (the feedback bandwidth):

      joint space:  Kp = w_b^2 M(q0),      Kv = 2 w_b M(q0)
      task space:   Kp = w_b^2 Lambda(q0), Kv = 2 w_b Lambda(q0),  Lambda = (J M^-1 J^T)^-1
                    Kd = w_b M(q0) (joint damping), Kn = 0.3 w_b^2 M(q0) (null-space posture)

  so u_fb = M(q0) (w_b^2 e1 + 2 w_b e2) decouples the joints at q0. w_b = 2 pi f_b with
  f_b = min(10 Hz, f_s / 50) by default (f_s = 1/dT): w_b dT <= 0.126, far inside the
  region where a sampled PD loop is stable (the limit is of order 1); a bandwidth above
  f_s / 10 is refused as not safely below the Nyquist frequency f_s / 2. In joint space
  the default bandwidth and damping are lowered where M(q) along the reference differs
  much from M(q0) (`along_reference`: a light, strongly coupled wrist such as Kinova's).
* Norm-optimal weights (learning/norm_optimal.py) in the output's units:

      Q = diag(I_m, I_m / w_b^2)        (position [rad or m], velocity weighted at w_b)
      R = rho (G0^T Q_p G0 + beta c G0_q^T G0_q),  rho = 0.1, beta = 0.1,
      c = tr(J^T Q_p J) / nv

  G0 = C_p (I - A)^-1 B the static gain from a held feedforward torque to the output
  position of the learner's closed loop linearised at (q0, v = 0), G0_q the same to the
  joint angles, J the output's position Jacobian (I in joint space): at low frequencies
  each iteration then multiplies the error by about rho (1 + beta) / (1 + rho (1 + beta))
  ~ 0.1 in joint space, whatever the arm's masses and the output's units; the second term
  charges torques for the joint motion they cause (a redundant arm's null space).
* Plant sub-steps: the URDF viscous friction F adds the stiff mode lambda_max =
  max eig(M(q0)^-1 F); classical RK4 is unstable for dT lambda > 2.79, so each sample is
  split into n = ceil(dT lambda_max / 1.0) RK4 steps (a margin of 2.8 for M(q) changing
  along the motion); the trial is still sampled at dT.
"""

from __future__ import annotations

import math

import numpy as np

from ilc_pin.config.sections import Gain
from ilc_pin.errors import ConfigError
from ilc_pin.model.robot import Robot

#: Default feedback bandwidth [Hz] and its cap as a fraction of the sampling rate.
DEFAULT_BANDWIDTH_HZ = 10.0
DEFAULT_FRACTION_OF_FS = 1.0 / 50.0
MAX_FRACTION_OF_FS = 1.0 / 10.0
#: Norm-optimal: rho (R relative to the static gain) and the joint-motion term's weight.
RHO = 0.1
BETA = 0.1
#: dT lambda per RK4 sub-step (RK4's real stability limit is 2.785).
STIFF_STEP = 1.0


def bandwidth(dt: float, hz: float | None = None, path: str = "feedback.bandwidth_hz") -> float:
    """w_b [rad/s] from a bandwidth in Hz (default min(10 Hz, f_s / 50))."""
    fs = 1.0 / dt
    if hz is None:
        hz = min(DEFAULT_BANDWIDTH_HZ, DEFAULT_FRACTION_OF_FS * fs)
    if hz > MAX_FRACTION_OF_FS * fs:
        raise ConfigError(f"'{path}': {hz:g} Hz is not safely below the Nyquist frequency "
                          f"{fs / 2:g} Hz at dT = {dt:g} s; choose at most "
                          f"{MAX_FRACTION_OF_FS * fs:g} Hz (f_s / 10), or a smaller dT")
    return 2.0 * math.pi * hz


def along_reference(robot: Robot, q0: np.ndarray, q_ref: np.ndarray, w: float,
                    dt: float) -> tuple[float, float]:
    """(w, zeta) keeping the sampled PD stable along the reference configurations q_ref
    (K, nq). With Kp = w^2 M(q0), Kv = 2 zeta w M(q0), the loop at q has the modes of
    mu = eig(M(q)^-1 M(q0)) (real, positive: a symmetric-definite pencil): stiffness
    w^2 mu, damping rate 2 zeta w mu. Held over a sample, both must stay small:
    w sqrt(mu_max) dT <= 0.25 and 2 zeta w mu_max dT <= 0.5 (zeta <= 1), so where M(q)
    changes much along the motion (a light, strongly coupled wrist) the loop is softer
    and less damped at q0, critically damped where M(q) is smallest."""
    M0 = robot.M(q0)
    mu = max(1.0, max(float(np.max(np.linalg.eigvals(np.linalg.solve(robot.M(q), M0)).real))
                      for q in q_ref))
    w = min(w, 0.25 / (np.sqrt(mu) * dt))
    return w, min(1.0, 0.25 / (w * mu * dt))


def joint_pd(robot: Robot, q0: np.ndarray, w: float,
             zeta: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(Kp, Kv), each (nv, nv): w^2 M(q0) [N m/rad], 2 zeta w M(q0) [N m s/rad]."""
    M = robot.M(q0)
    return w * w * M, 2.0 * zeta * w * M


def task_pd(robot: Robot, J: np.ndarray, q0: np.ndarray, w: float) -> dict[str, np.ndarray]:
    """Kp, Kv (m, m) from the task-space inertia Lambda(q0) = (J M^-1 J^T)^-1; Kd, Kn
    (nv, nv) from M(q0); J: the task Jacobian at q0, shape (m, nv). The joint damping and
    the posture stiffness are softer than the task loop (factors 1/2 and 0.3, chosen on
    the arms of the templates' table, docs/guide/robots.md): stiffer ones make the first
    updates large and the run converge slowly (UR10), softer ones let the null space
    drift (UR3)."""
    M = robot.M(q0)
    Lam = np.linalg.inv(J @ np.linalg.solve(M, J.T))
    Lam = 0.5 * (Lam + Lam.T)
    return {"Kp": w * w * Lam, "Kv": 2.0 * w * Lam, "Kd": w * M, "Kn": 0.3 * w * w * M}


def norm_optimal_Q(m: int, w: float) -> np.ndarray:
    """Q = diag(I_m, I_m / w^2), shape (2m, 2m)."""
    return np.diag(np.concatenate([np.ones(m), np.full(m, 1.0 / (w * w))]))


def norm_optimal_R(G0: np.ndarray, G0_q: np.ndarray, Q_p: np.ndarray,
                   J: np.ndarray) -> np.ndarray:
    """R = rho (G0^T Q_p G0 + beta c G0_q^T G0_q), c = tr(J^T Q_p J) / nv.

    G0 (m, nv): static gain from a held torque to the output position; G0_q (nv, nv): to
    the joint angles; J (m, nv): the output's position Jacobian at q0 (I in joint space).
    The second term charges every torque for the joint motion it causes, in output units
    (c: a typical squared lever arm): it makes R definite and keeps the update out of
    directions the output barely sees (a redundant arm's null space, a light wrist)."""
    c = float(np.trace(J.T @ Q_p @ J)) / G0.shape[1]
    R = G0.T @ Q_p @ G0 + BETA * c * (G0_q.T @ G0_q)
    return RHO * 0.5 * (R + R.T)


def static_gain(A: np.ndarray, B: np.ndarray, C_p: np.ndarray) -> np.ndarray:
    """G0 = C_p (I - A)^-1 B of one linearised sample (A (n, n), B (n, nv), C_p (m, n))."""
    return C_p @ np.linalg.solve(np.eye(len(A)) - A, B)


def stiff_rate(robot: Robot, q: np.ndarray) -> float:
    """lambda_max = max eig(M(q)^-1 F) [1/s], the fastest mode of the URDF friction."""
    F = robot.damping
    if not np.any(F):
        return 0.0
    return float(np.max(np.linalg.eigvals(np.linalg.solve(robot.M(q), np.diag(F))).real))


def substeps(robot: Robot, q: np.ndarray, dt: float) -> tuple[int, float]:
    """(n, dT lambda_max): RK4 sub-steps per sample for the URDF friction at q."""
    stiff = dt * stiff_rate(robot, q)
    return max(1, math.ceil(stiff / STIFF_STEP)), stiff


def plant_alone_unstable(plant: object, q0: np.ndarray, samples: int = 200,
                         limit: float = 1e3) -> bool:
    """True if the torque plant, holding its own gravity torque from rest at q0 (no
    feedback, no learning), leaves |v| < limit within `samples` steps: the integrator is
    unstable at dT (stiff URDF friction with too few sub-steps), whatever the gains."""
    robot = getattr(plant, "robot", None)
    if robot is None:
        return False
    v = np.zeros(robot.nv)
    u = robot.n(q0, v)
    q = q0.copy()
    with np.errstate(all="ignore"):
        for _ in range(samples):
            q, v = plant.step(q, v, u)  # type: ignore[attr-defined]
            if not np.all(np.abs(v) < limit):
                return True
    return False


def gain_matrix(value: Gain, rows: int, cols: int, path: str) -> np.ndarray:
    """A scalar (times identity), a vector (diagonal) or a full matrix, shape (rows, cols)."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 0 and rows == cols:
        return float(a) * np.eye(rows)
    if a.ndim == 1 and len(a) == rows == cols:
        return np.diag(a)
    if a.ndim == 2 and a.shape == (rows, cols):
        return a
    expected = f"a {rows}x{cols} matrix" + (
        f", {rows} diagonal values or one number" if rows == cols else "")
    raise ConfigError(f"'{path}': expected {expected}, got shape {a.shape} ({value!r})")


def vector(value: list[float] | None, n: int, path: str) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape != (n,):
        raise ConfigError(f"'{path}': expected {n} values, got {len(a) if a.ndim else 1} "
                          f"({value!r})")
    return a
