"""Robot objects for the external-plant tests (`plant.external.object`): each plays the
command on a simulated arm the learner does not know exactly and logs it as a robot would
(`recording.record`), or fails in one of the ways a real robot side can."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

from ilc_pin.config.sections import load_config
from ilc_pin.experiment import build_experiment
from ilc_pin.io.logwriters import write_log
from ilc_pin.io.recording import record


class SimRobot:
    """Plays each command on the experiment of `config` (its plant is the true robot).

    returns: "log" (a MeasuredLog), "path" (a CSV file written beside the config), or
    "dict" (t, q, v arrays); fail_at: raise in that trial while the file `marker` does
    not exist (then creates it, so a resumed run gets past the failure); exit_code: fail
    by calling sys.exit(exit_code) instead, as robot code that ends itself does; stamps:
    False leaves the command's start out of the log (no command_t0)."""

    def __init__(self, config: str, returns: str = "log", fail_at: int | None = None,
                 marker: str | None = None, exit_code: int | None = None,
                 stamps: bool = True) -> None:
        self.experiment = build_experiment(load_config(config))
        self.folder = Path(config).parent
        self.returns, self.fail_at, self.marker = returns, fail_at, marker
        self.exit_code = exit_code
        self.stamps = stamps
        self.starts: list[np.ndarray] = []

    def start(self, q0: np.ndarray, v0: np.ndarray) -> None:
        self.starts.append(q0)

    def play(self, command):
        i = command.iteration
        if i == self.fail_at and not (self.marker and Path(self.marker).exists()):
            if self.marker:
                Path(self.marker).touch()
            if self.exit_code is not None:
                sys.exit(self.exit_code)
            raise RuntimeError(f"emergency stop pressed during trial {i}")
        ex = self.experiment
        u_ff = ex.channel.learned(command.command, command.q_ref)
        trial = ex.runner.run(i, u_ff)
        log = record(trial, command.joint_names, rate_hz=500.0, lead_in=0.2, seed=i,
                     delay_samples=0, noise_std=1e-6)
        if not self.stamps:
            log = dataclasses.replace(log, command_t0=None)
        if self.returns == "path":
            return write_log(self.folder / f"robot_trial_{i}.csv", log)
        if self.returns == "dict":
            return {"t": log.t, "q": log.q, "command_t0": log.command_t0}
        return log


class NoPlay:
    """Lacks the protocol: no play method."""

    def run(self, command):
        return None


def garbage_robot():
    """A factory whose robot returns something that is not a trial."""
    class Garbage:
        def play(self, command):
            return 42
    return Garbage()
