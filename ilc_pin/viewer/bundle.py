"""What the replay page receives about a result folder (run, session or sweep member):
once, the arm (kinematic tree and decimated meshes, `arm.py`), the time grid, the reference
and the limits; then each trial as compact float32 arrays (base64): q(t) for the page's own
forward kinematics, the traced frame's path (from Pinocchio), the tracking error e1(t) and
the applied command u(t).

A trial is sent with every `stride`-th sample (and the last): the stride keeps the trial
arrays of an exported page under TRIAL_BUDGET bytes (at least MIN_SAMPLES samples per
trial), so a long run still loads fast. `FolderFeed` serves a folder that is still being
written: it reads each new trial file once, when it lands.
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np

from ilc_pin.errors import ResultsError
from ilc_pin.model.robot import Robot
from ilc_pin.store.results import (expected_shape, list_trials, load_run, read_summary,
                                   read_trial)
from ilc_pin.trial import Trial
from ilc_pin.viewer.arm import b64, kinematics, outline, parts
from ilc_pin.viewer.geometry import camera_direction, frame_points
from ilc_pin.viewer.scene import (
    end_effector_frame,
    fk_path,
    joint_reference,
    run_robot,
    task_reference_path,
)

log = logging.getLogger(__name__)

#: Bytes of trial arrays an exported page may hold (before base64).
TRIAL_BUDGET = 1_200_000
#: Samples per trial kept at least (and at most MAX_SAMPLES) whatever the budget.
MIN_SAMPLES, MAX_SAMPLES = 150, 1000
#: Reference beads drawn along the reference path.
BEADS = 40


def stride_for(n_samples: int, n_trials: int, columns: int) -> int:
    """Keep every stride-th sample so that n_trials trials of `columns` float32 columns fit
    TRIAL_BUDGET, with MIN_SAMPLES <= kept <= MAX_SAMPLES (or all there are)."""
    fit = TRIAL_BUDGET // max(4 * columns * max(n_trials, 1), 1)
    keep = min(max(fit, MIN_SAMPLES), MAX_SAMPLES, n_samples)
    return max(1, math.ceil(n_samples / keep))


def sample_index(n_samples: int, stride: int) -> np.ndarray:
    """Indices 0, stride, 2 stride, ... and always the last sample."""
    k = np.arange(0, n_samples, stride)
    return k if k[-1] == n_samples - 1 else np.append(k, n_samples - 1)


class FolderFeed:
    """A result folder as the page sees it: `head()` once, `trials(after)` as they land.

    Trials are read leniently (a run may be writing): the first unreadable file ends the
    list for now and is tried again at the next poll.
    """

    def __init__(self, directory: str | Path, frame: str | None = None,
                 expected_trials: int | None = None) -> None:
        self.directory = Path(directory)
        run = load_run(self.directory, readable_only=True)
        if not run.trials:
            raise ResultsError(f"{self.directory} has no finished trial to show (no readable "
                               f"{self.directory / 'trials' / 'trial_0000.npz'}); the run was "
                               "stopped before its first trial ended: run it again or "
                               "`--resume` it")
        self.config = run.config
        self.name = run.name
        self.robot: Robot = run_robot(run)
        output = dict(self.config.get("output") or {})
        self.output_type = str(output.get("type", "joint"))
        self.axes = [str(a) for a in output.get("axes") or ["x", "y"]]
        self.frame = frame or output.get("frame") or end_effector_frame(self.robot)
        self.robot.frame_id(self.frame)  # RobotError listing the frames if unknown
        first = run.trials[0]
        self.m = first.m
        columns = self.robot.nq + 3 + self.m + self.robot.nv
        max_it = (self.config.get("stop") or {}).get("max_iterations")
        n = expected_trials or max(len(run.trials), int(max_it or 0) + 1, 1)
        self.stride = stride_for(len(first.t), n, columns)
        self.k = sample_index(len(first.t), self.stride)
        self._first = first
        self._head: dict[str, Any] | None = None
        self._trials = run.trials[:1] + run.trials[-1:]
        self.options: dict[str, Any] = {"initial": None, "speed": 1.0}
        self._sent: dict[int, dict[str, Any]] = {}
        for trial in run.trials:
            self._sent[trial.index] = self.trial(trial)

    # ---- what is sent once -----------------------------------------------------------
    def head(self) -> dict[str, Any]:
        """Robot, time grid, reference, limits, names: everything but the trials (built
        once: a live server sends it with every page it serves)."""
        if self._head is None:
            self._head = self._build_head()
        return self._head

    def _build_head(self) -> dict[str, Any]:
        first, robot = self._first, self.robot
        q0 = np.asarray(first.q[0], float)
        if self.output_type == "joint":
            q_ref = joint_reference(first.r, robot)
            ref_path = fk_path(robot, q_ref, self.frame)
            names = robot.joint_names
            unit = "rad"
        else:
            q_ref = None
            ref_path = task_reference_path(first.r, self.axes, robot.frame_position(q0, self.frame))
            names = self.axes
            unit = "m"
        drawn = parts(robot)
        corners = drawn.pop("corners")
        beads = np.unique(np.linspace(0, len(ref_path) - 1, BEADS).round().astype(int))
        stop = self.config.get("stop") or {}
        return {
            "run": self.name, "robot": robot.name, "frame": self.frame,
            "kind": self.kind(), "output": self.output_type,
            "axes": list(names), "error_unit": unit, "joints": robot.joint_names,
            "nq": robot.nq, "nv": robot.nv, "m": self.m,
            "t": b64(first.t[self.k] - first.t[0], "f4"), "samples": len(self.k),
            "stride": self.stride, "dt": float(first.t[1] - first.t[0]) * self.stride,
            "T": float(first.t[-1] - first.t[0]),
            "tolerance": _number(stop.get("tolerance")),
            "kinematics": kinematics(robot), **drawn,
            "camera": self.camera(corners, q_ref, ref_path),
            "reach": float(np.linalg.norm(robot.frame_position(q0, self.frame))),
            "reference": {"path": b64(ref_path[self.k], "f4"),
                          "beads": b64(ref_path[beads], "f4"),
                          "q": None if q_ref is None else b64(q_ref[self.k], "f4")},
            "limits": self.limits(),
        }

    def camera(self, corners: list[tuple[int, np.ndarray]], q_ref: np.ndarray | None,
               ref_path: np.ndarray) -> dict[str, list[float]]:
        """A camera (world position and target [m]) that sees the arm at a few poses of
        each trial and every path: from the side, a little above (`camera_direction`)."""
        poses = [t.q[k] for t in self._trials for k in np.linspace(0, len(t.q) - 1, 5, dtype=int)]
        if q_ref is not None:
            poses += [q_ref[k] for k in np.linspace(0, len(q_ref) - 1, 5, dtype=int)]
        poses = [q for q in poses if np.isfinite(q).all()]
        paths = np.vstack([ref_path] + [fk_path(self.robot, t.q[::max(1, len(t.q) // 50)], self.frame)
                                         for t in self._trials if np.isfinite(t.q).all()])
        points = np.vstack([paths] + [outline(self.robot, corners, q) for q in poses])
        view = frame_points(points, camera_direction(paths, self.planar()), aspect=1.0,
                            margin=1.12)
        return {"target": view.target.tolist(), "position": (view.target + view.offset).tolist()}

    def planar(self) -> bool:
        """Every joint turns about the world z axis at q = 0 (a planar arm in the xy plane)."""
        joints = kinematics(self.robot)
        return all(j["type"] != "P" and abs(abs(j["axis"][2]) - 1) < 1e-9 for j in joints) and \
            all(abs(abs(_world_z(self.robot, j)) - 1) < 1e-9 for j in range(1, self.robot.model.njoints))

    def kind(self) -> str:
        if (self.directory / "session.json").is_file():
            return "session"
        if (self.directory / "member.json").is_file():
            return "sweep member"
        return "run"

    def limits(self) -> dict[str, Any]:
        """The command's limit per joint [N m]: the configured saturation, else the URDF's
        effort limits (None where the URDF gives none)."""
        from ilc_pin.config.sections import parse_config
        from ilc_pin.model.build import u_limit

        label, values = "URDF effort limit", self.robot.limits.tau_max
        try:
            cfg = parse_config(self.config, self.directory)
            sat = u_limit(cfg, self.robot)
            if sat is not None:
                label, values = "saturation limit", sat
        except Exception as exc:  # noqa: BLE001 (a config of another version: the URDF's limits)
            log.info("cannot read the saturation of %s (%s)", self.directory, exc)
        vals = [float(v) if np.isfinite(v) and v > 0 else None for v in np.asarray(values)]
        return {"label": label, "u_max": vals}

    # ---- trials ----------------------------------------------------------------------
    def trial(self, trial: Trial) -> dict[str, Any]:
        """One trial's arrays at the page's samples (non-finite values kept as NaN)."""
        k = self.k
        q = np.asarray(trial.q, float)
        finite = np.isfinite(q).all(axis=1)
        n_ok = len(q) if finite.all() else int(np.argmin(finite))
        q_shown = q.copy()
        if 0 < n_ok < len(q):  # a diverged trial: the arm holds its last finite pose
            q_shown[n_ok:] = q[n_ok - 1]
        path = np.full((len(q), 3), np.nan)
        if n_ok:
            path[:n_ok] = fk_path(self.robot, q[:n_ok], self.frame)
        u = np.asarray(trial.u, float)
        u_k = u[np.minimum(k, len(u) - 1)]
        return {"index": int(trial.index), "J": _number(trial.J), "diverged": bool(trial.diverged),
                "phase": str(trial.phase),
                "probe": trial.purpose == "probe" or "probe" in str(trial.phase),
                "from_motion": trial.J_relative_to == "motion",
                "finite": int(np.searchsorted(k, n_ok)),
                "q": b64(q_shown[k], "f4"), "path": b64(path[k], "f4"),
                "e": b64(np.asarray(trial.e, float)[k, :self.m], "f4"), "u": b64(u_k, "f4")}

    def trials(self, after: int = -1) -> list[dict[str, Any]]:
        """Trials with index > after, reading files that landed since the last call."""
        shape = expected_shape(self.config)  # a trial of another robot is not this run's
        for path in list_trials(self.directory)[len(self._sent):]:
            try:
                trial = read_trial(path, shape=shape)
            except ResultsError as exc:
                log.info("%s; trying again at the next poll", exc)
                break
            self._sent[trial.index] = self.trial(trial)
        return [self._sent[i] for i in sorted(self._sent) if i > after]

    def status(self) -> dict[str, Any]:
        """The run's state from summary.json (and, for a session, each command's verdict)."""
        try:
            summary = read_summary(self.directory)
        except ResultsError as exc:
            summary = {"stop_reason": None, "problem": str(exc)}
        state: dict[str, Any] = {"stop_reason": summary.get("stop_reason"),
                                 "best_trial": summary.get("best_trial"),
                                 "problem": summary.get("problem")}
        state["safety"] = self.safety()
        return state

    def safety(self) -> dict[str, Any]:
        """Per command iteration its safety verdict (sessions only): {iteration: {...}}."""
        path = self.directory / "session.json"
        if not path.is_file():
            return {}
        try:
            commands = json.loads(path.read_text()).get("commands", [])
        except (OSError, ValueError, AttributeError):
            return {}
        out = {}
        for c in commands:
            if isinstance(c, dict) and "iteration" in c:
                out[str(c["iteration"])] = {"source": c.get("source"), "safety": c.get("safety")}
        return out

    def page_data(self) -> dict[str, Any]:
        return {**self.head(), **self.options, "trials": self.trials(), "status": self.status()}


def _world_z(robot: Robot, joint: int) -> float:
    """z component of a joint's axis in the world at q = 0."""
    import pinocchio as pin

    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, pin.neutral(robot.model))
    axis = kinematics(robot)[joint - 1]["axis"]
    return float((data.oMi[joint].rotation @ np.asarray(axis))[2])


def _number(x: Any) -> float | None:
    try:
        value = float(x)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None
