"""A simulated robot the learner does not know, playing the commands of a learning session.

`truth_config(data)` turns a shipped robot config into the robot's "truth": link inertias
+20 %, viscous joint friction, and (position channel) servo gains 20 % off. `play` runs the
command in DIR/command.npz on that robot from q0 and returns its log as a robot would
record it (500 Hz, 0.1 ms time-stamp jitter, a 0.3 s lead-in, a delay of 2 samples,
measurement noise 1e-4 rad)."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ilc_pin.config.sections import parse_config
from ilc_pin.experiment import build_experiment
from ilc_pin.model.build import build_robot

INERTIA_SCALE = 1.2
SERVO_SCALE = 0.8
FRICTION = 0.5  # viscous joint friction [N m s/rad] the learner does not model
#: How the robot logs a trial (`ilc_pin.recording.record`): 500 Hz, time-stamp jitter [s],
#: lead-in [s], the log's lag behind the command [samples of the trial grid], noise [rad].
LOG = dict(rate_hz=500.0, jitter=1e-4, lead_in=0.3, delay_samples=2, noise_std=1e-4)


def link_names(robot_cfg: Any) -> list[str]:
    """The body frames moved by the robot's joints (every link with an inertia)."""
    robot = build_robot(robot_cfg)
    model = robot.model
    return [f.name for f in model.frames
            if f.type == pin.FrameType.BODY and f.parentJoint > 0]


def truth_config(data: dict[str, Any]) -> dict[str, Any]:
    """The config of the robot that plays the commands (see the module docstring)."""
    data = copy.deepcopy(data)
    cfg = parse_config(data)
    robot = dict(data["robot"])
    robot["inertia"] = [{"link": name, "scale": INERTIA_SCALE}
                        for name in link_names(cfg.robot)]
    robot["damping"] = {j: FRICTION for j in build_robot(cfg.robot).joint_names}
    plant: dict[str, Any] = {"robot": robot}
    if cfg.channel.type == "position":
        servo = dict(data["channel"]["servo"])
        for key in ("Kp", "Kv"):
            servo[key] = (np.asarray(servo[key], float) * SERVO_SCALE).tolist()
        plant["servo"] = servo
    data["plant"] = plant
    return data


class Robot:
    """Plays command files on the truth plant and records each trial as a log."""

    def __init__(self, data: dict[str, Any]) -> None:
        self.experiment = build_experiment(parse_config(truth_config(data)))
        self.names = self.experiment.robot.joint_names
        self.trials = 0

    def play(self, command_file: Path, **record_options: Any):
        from ilc_pin.io.recording import record

        ex = self.experiment
        with np.load(command_file) as z:
            assert list(z["joint_names"]) == self.names
            assert np.allclose(z["q0"], ex.runner.q0)
            u_ff = ex.channel.learned(z["command"], z["q_ref"])
        trial = ex.runner.run(self.trials, u_ff)
        options = LOG | {"seed": self.trials} | record_options
        self.trials += 1
        return trial, record(trial, self.names, **options)
