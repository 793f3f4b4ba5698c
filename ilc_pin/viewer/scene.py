"""What a replay shows, as plain arrays: no meshcat here.

A `Replay` holds, for each chosen iteration, the joint trajectory and the traced path of the
end-effector frame, plus the reference path (and, for joint-space runs, the reference
configurations the translucent "ghost" arm follows). `timeline` maps animation time to
(iteration, sample) so the viewer, the HTML export and the tests agree on what is shown when.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ilc_pin.errors import ResultsError, RobotError
from ilc_pin.model.registry import entry
from ilc_pin.model.robot import Robot
from ilc_pin.store.results import Run
from ilc_pin.trial import Trial
from ilc_pin.viewer.runs import load_finished_run, parse_iterations

log = logging.getLogger(__name__)

#: End-effector frame names tried, in order, when the config names none.
EE_FRAME_GUESSES = ("ee", "tool0", "end_effector", "ee_link", "tcp")


@dataclass(frozen=True)
class Segment:
    """One chosen iteration. t: (N+1,) [s]; q: (N+1, nq) [rad], non-finite samples of a
    diverged trial replaced by the last finite one; path: (P, 3) [m] world positions of the
    end-effector frame up to the first non-finite sample (P <= N+1)."""

    index: int
    J: float
    diverged: bool
    t: np.ndarray
    q: np.ndarray
    path: np.ndarray

    @property
    def T(self) -> float:
        return float(self.t[-1] - self.t[0])


@dataclass(frozen=True)
class Replay:
    """Everything one replay draws. reference_path: (N+1, 3) [m]; q_ref: (N+1, nq) [rad] for
    joint-space runs (the ghost arm), None for task-space runs."""

    run: Run
    robot: Robot
    frame: str
    output_type: str
    segments: tuple[Segment, ...]
    reference_path: np.ndarray
    q_ref: np.ndarray | None

    @property
    def indices(self) -> list[int]:
        return [s.index for s in self.segments]


def load_replay(directory: str | Path, iterations: str | Sequence[int | str] | None = None,
                frame: str | None = None) -> Replay:
    """Read a result folder and compute what its replay shows.

    iterations: "0,5,last" or a list like [0, 5, "last"] (default: first and last finished
    trial); frame: the traced frame (default: the task frame, else the robot's end effector).
    Raises ResultsError (folder missing or without trials, iteration out of range) or
    RobotError (the run's URDF can no longer be found).
    """
    run = load_finished_run(directory)
    chosen = parse_iterations(iterations, len(run.trials), run.J)
    robot = run_robot(run)
    output = dict(run.config.get("output") or {})
    out_type = str(output.get("type", "joint"))
    frame = frame or output.get("frame") or end_effector_frame(robot)
    robot.frame_id(frame)  # RobotError listing the frames if unknown
    segments = tuple(_segment(robot, run.trials[i], frame) for i in chosen)
    r = run.trials[chosen[-1]].r
    q0 = segments[0].q[0]
    if out_type == "joint":
        q_ref = joint_reference(r, robot)
        ref_path = fk_path(robot, q_ref, frame)
    else:
        q_ref = None
        ref_path = task_reference_path(r, list(output.get("axes") or ["x", "y"]),
                                       robot.frame_position(q0, frame))
    return Replay(run, robot, frame, out_type, segments, ref_path, q_ref)


def run_robot(run: Run) -> Robot:
    """The learner's robot of a run, rebuilt from its resolved config."""
    from ilc_pin.config.sections import RobotCfg
    from ilc_pin.model.build import build_robot

    try:
        cfg = RobotCfg.validate(run.config["robot"])
    except Exception as exc:
        raise ResultsError(f"{run.directory}/config.yaml has no valid 'robot' section: {exc}") \
            from exc
    try:
        return build_robot(cfg)
    except RobotError as exc:
        raise RobotError(f"cannot rebuild the robot of result folder {run.directory} (robot "
                         f"source '{cfg.source}'): {exc}. Restore the URDF at that path, or "
                         f"edit 'robot.source' in {run.directory}/config.yaml") from exc


def end_effector_frame(robot: Robot) -> str:
    """The registry's tool centre point (e.g. panda_hand_tcp), else its tool frame, else a
    frame named like one, else the tip of the moving chain (never a frame of a locked
    branch, such as a locked leg's foot)."""
    e = entry(robot.name)
    if e is not None and e.tcp and e.tcp in robot.frame_names:
        return e.tcp
    if e is not None and e.end_effector:
        return e.end_effector
    for name in EE_FRAME_GUESSES:
        if name in robot.frame_names:
            return name
    return robot.tip_frame()


def fk_path(robot: Robot, q: np.ndarray, frame: str) -> np.ndarray:
    """World positions of `frame` along q (K, nq), shape (K, 3) [m]."""
    return np.array([robot.frame_position(qk, frame) for qk in q]).reshape(-1, 3)


def task_reference_path(r: np.ndarray, axes: Sequence[str], start: np.ndarray) -> np.ndarray:
    """Task reference r[:, :m] along world `axes` ("x", "y", "z") as 3-D points, shape
    (N+1, 3) [m]; the axes the task does not track stay at the start position's value."""
    p = np.tile(np.asarray(start, float), (len(r), 1))
    for i, axis in enumerate(axes):
        p[:, "xyz".index(axis)] = r[:, i]
    return p


def joint_reference(r: np.ndarray, robot: Robot) -> np.ndarray:
    """The reference as configurations (N+1, nq): joint angles (nv each) made q."""
    m = r.shape[1] // 2
    if m != robot.nv:
        raise ResultsError(f"joint-space reference has {m} coordinates but robot "
                           f"'{robot.name}' has nv = {robot.nv}; the result folder does not "
                           "match its robot")
    return robot.configuration(r[:, :m])


def _segment(robot: Robot, trial: Trial, frame: str) -> Segment:
    q = np.asarray(trial.q, float)
    finite = np.isfinite(q).all(axis=1)
    n_ok = len(q) if finite.all() else int(np.argmin(finite))
    if n_ok == 0:
        raise ResultsError(f"trial {trial.index} has no finite state to show; choose another "
                           "iteration")
    q_shown = q.copy()
    q_shown[n_ok:] = q[n_ok - 1]
    if n_ok < len(q):
        log.warning("trial %d diverged at t = %.3f s; the arm holds its last finite pose",
                    trial.index, trial.t[n_ok])
    return Segment(trial.index, float(trial.J), bool(trial.diverged), np.asarray(trial.t, float),
                   q_shown, fk_path(robot, q[:n_ok], frame))
