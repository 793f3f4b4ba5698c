"""Task-space outputs (paper eq. 2-4): y = [p; p_dot] of a frame, p a subset of world axes.

    p = h(q)[axes],  p_dot = J(q) q_dot,  G(x) = [[J, 0], [J_dot, J]]  (or [[J, 0], [0, J]])

J is the frame Jacobian's translational rows, world-aligned at the frame origin
(Pinocchio LOCAL_WORLD_ALIGNED). The manipulability w = sqrt(det(J J^T)) is tracked along
every trial; a trial whose w falls below `singular_threshold` times w(q0) stops the run
("singular"): the pseudoinverse-based updates computed near a singularity are huge and
drive the next trial away (paper Example 2A, undamped).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Sequence

import numpy as np
import pinocchio as pin

from ilc_pin.errors import ConfigError
from ilc_pin.model.outputs import OutputMap
from ilc_pin.model.placement import movable_axes, reach
from ilc_pin.model.robot import Robot

if TYPE_CHECKING:
    from ilc_pin.config.sections import Config
    from ilc_pin.trial import Trial

AXES = {"x": 0, "y": 1, "z": 2}


def manipulability(J: np.ndarray) -> np.ndarray:
    """w = sqrt(det(J J^T)) for a stack of Jacobians (..., m, n) -> (...)."""
    return np.sqrt(np.maximum(np.linalg.det(J @ np.swapaxes(J, -1, -2)), 0.0))


def time_average(t: np.ndarray, w: np.ndarray) -> float:
    """(1/T) integral of w dt by the trapezoid rule (the paper's 'time integral of w')."""
    return float(np.sum(0.5 * (w[1:] + w[:-1]) * np.diff(t)) / (t[-1] - t[0]))


class TaskOutput(OutputMap):
    """y = [p; p_dot] of `frame` along `axes` (indices into x, y, z)."""

    def __init__(self, robot: Robot, frame: str, axes: Sequence[int], full_G: bool = True,
                 singular_threshold: float = 0.15) -> None:
        self.robot = robot
        self.frame = frame
        self.fid = robot.frame_id(frame)
        self.axes = list(axes)
        self.m = len(self.axes)
        self.nv = robot.nv
        self.full_G = full_G
        self.singular_threshold = singular_threshold
        self._model = robot.model
        self._data = robot.model.createData()
        self.last_J = np.zeros((self.m, self.nv))
        self.last_q = np.zeros(robot.nq)
        self.w0 = 1.0  # manipulability at q0, set by `set_start`

    def set_start(self, q0: np.ndarray) -> None:
        """Remember w(q0): the singularity test is relative to it."""
        self.w0 = float(manipulability(self.position_jacobian(q0)[1]))

    # ---- kinematics ------------------------------------------------------------------
    def position_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(p, J): frame position on the chosen axes (m,) [m] and its Jacobian (m, nv)."""
        model, data = self._model, self._data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacement(model, data, self.fid)
        J = pin.getFrameJacobian(model, data, self.fid, pin.LOCAL_WORLD_ALIGNED)[self.axes]
        return data.oMf[self.fid].translation[self.axes], J

    def jacobian_dot(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """J_dot along v, shape (m, nv)."""
        model, data = self._model, self._data
        pin.computeJointJacobiansTimeVariation(model, data, q, v)
        pin.updateFramePlacement(model, data, self.fid)
        return pin.getFrameJacobianTimeVariation(model, data, self.fid,
                                                 pin.LOCAL_WORLD_ALIGNED)[self.axes]

    def jacobians(self, q: np.ndarray) -> np.ndarray:
        """J along a trajectory, shape (K, m, nv)."""
        return np.array([self.position_jacobian(qk)[1] for qk in q])

    # ---- OutputMap -------------------------------------------------------------------
    def measure(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        p, J = self.position_jacobian(q)
        self.last_J, self.last_q = J, q
        return np.concatenate((p, J @ v))

    def G_all(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        K, m, n = len(q), self.m, self.nv
        G = np.zeros((K, 2 * m, 2 * n))
        for k in range(K):
            J = self.position_jacobian(q[k])[1]
            G[k, :m, :n] = J
            G[k, m:, n:] = J
            if self.full_G:
                G[k, m:, :n] = self.jacobian_dot(q[k], v[k])
        return G

    def initial_velocity(self, q0: np.ndarray, r2_0: np.ndarray) -> np.ndarray:
        """q_dot(0) = J^+ r2(0): the output starts on the reference velocity."""
        return np.linalg.pinv(self.position_jacobian(q0)[1]) @ r2_0

    # ---- what task-space runs add to trials and summaries ----------------------------
    def extras(self, q: np.ndarray, v: np.ndarray) -> dict[str, np.ndarray]:
        """Manipulability w(q_k), shape (N+1,), and the samples where it is singular."""
        finite = np.isfinite(q).all(axis=1)
        w = np.full(len(q), np.nan)
        if finite.any():
            w[finite] = manipulability(self.jacobians(q[finite]))
        return {"manipulability": w,
                "singular": finite & (w < self.singular_threshold * self.w0)}

    def trial_values(self, trial: "Trial") -> dict[str, Any]:
        """The per-trial numbers kept for the summary: mean and minimum manipulability."""
        w = trial.extra["manipulability"]
        return {"manipulability_mean": time_average(trial.t, w) if np.isfinite(w).all()
                else None,
                "manipulability_min": float(np.nanmin(w)) if np.isfinite(w).any() else None}

    def summary_extras(self, records: list[Any], loop: Any
                       ) -> dict[str, Any]:
        """manipulability_mean/min per trial; before/after for runs with several phases."""
        out: dict[str, Any] = {key: [r.values[key] for r in records]
                               for key in ("manipulability_mean", "manipulability_min")}
        if len(loop.phases) > 1:
            first = loop.phases[0].name
            last_first = max(i for i, r in enumerate(records) if r.phase == first)
            out["manipulability_before"] = records[last_first].values["manipulability_mean"]
            out["manipulability_after"] = records[-1].values["manipulability_mean"]
        return out


def follow(output: OutputMap, r: np.ndarray, q0: np.ndarray, dt: float,
           newton_steps: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Joint states q (K, nq), v (K, nv) that follow the task reference r (K, 2m), sampled
    every dt [s], by differential inverse kinematics from q0: q_k predicted from
    q_{k-1} + dt v_{k-1}, corrected by Newton steps q += J^+ (r1_k - p(q)), and the
    least-norm velocity v_k = J(q_k)^+ r2_k (J the position rows of the output's G)."""
    m, robot = output.m, getattr(output, "robot", None)
    nq = len(q0)
    nv = robot.nv if robot is not None else nq
    zero = np.zeros(nv)
    integrate = (lambda q, dq: q + dq) if robot is None else robot.integrate

    def J_pinv(q: np.ndarray) -> np.ndarray:
        return np.linalg.pinv(output.G_all(q[None], zero[None])[0, :m, :nv])

    q, v = np.empty((len(r), nq)), np.empty((len(r), nv))
    for k in range(len(r)):
        qk = q0.copy() if k == 0 else integrate(q[k - 1:k], dt * v[k - 1:k])[0]
        for _ in range(newton_steps if k else 0):
            step = J_pinv(qk) @ (r[k, :m] - output.measure(qk, zero)[:m])
            qk = integrate(qk[None], step[None])[0]
        q[k], v[k] = qk, J_pinv(qk) @ r[k, m:]
    return q, v


#: Points at which `least_manipulable` follows a reference (every k-th sample).
FOLLOW_POINTS = 200


def least_manipulable(output: TaskOutput, r: np.ndarray, q0: np.ndarray, dt: float
                      ) -> tuple[int, float, float]:
    """(sample k, w_k / w(q0), tracking miss [m]) at the least manipulable point of the
    joint path that follows r (`follow` on every k-th of about FOLLOW_POINTS samples, with
    Newton steps enough for the coarser step): what the run's singularity stop would see."""
    stride = max(1, len(r) // FOLLOW_POINTS)
    idx = np.arange(0, len(r), stride)
    q, _ = follow(output, r[idx], q0, dt * stride, newton_steps=5)
    w0 = manipulability(output.position_jacobian(q0)[1])
    w = np.array([manipulability(output.position_jacobian(qk)[1]) for qk in q])
    miss = max(float(np.linalg.norm(output.position_jacobian(qk)[0] - r[k, :output.m]))
               for qk, k in zip(q, idx))
    i = int(np.argmin(w))
    return int(idx[i]), float(w[i] / w0) if w0 > 0 else 0.0, miss


def build_task_output(cfg: "Config", robot: Robot) -> TaskOutput:
    """The task output of a config, with its checks (frame, axes)."""
    out = cfg.output
    frame, axes = task_frame_and_axes(cfg, robot)
    return TaskOutput(robot, frame, axes, out.jacobian == "full", out.singular_threshold)


def task_frame_and_axes(cfg: "Config", robot: Robot) -> tuple[str, list[int]]:
    """output.frame and output.axes resolved (`auto`: placement.py), with their checks."""
    out = cfg.output
    if out.frame is None:
        raise ConfigError("'output.frame' is required for a task-space output (or `auto`: "
                          "the tool frame); frames: " + ", ".join(robot.frame_names))
    frame = out.frame
    if frame == "auto" and "auto" not in robot.frame_names:
        from ilc_pin.model.registry import tool_frame

        frame = tool_frame(robot)
    robot.frame_id(frame, "output.frame")  # the error names the config field
    if out.axes == "auto":
        return frame, movable_axes(robot, frame)
    if not out.axes:
        raise ConfigError("'output.axes' is empty: choose one or more of x, y, z")
    if len(set(out.axes)) != len(out.axes):
        raise ConfigError(f"'output.axes' {out.axes} repeats an axis: list each at most once")
    return frame, [AXES[a] for a in out.axes]


def check_workspace(output: TaskOutput, r: np.ndarray) -> None:
    """Refuse a task reference that leaves the ball the arm can reach (on the task axes)."""
    centre, radius = reach(output.robot, output.frame)
    p = r[:, :output.m] - centre[output.axes]
    far = np.linalg.norm(p, axis=1)
    if far.max() > radius * (1 + 1e-9):
        k = int(far.argmax())
        raise ConfigError(
            f"the reference leaves the workspace: at sample {k} it is {far[k]:.3f} m from the "
            f"first joint, but frame '{output.frame}' reaches at most {radius:.3f} m; "
            "shrink 'reference.amplitude' or move 'reference.start'")
