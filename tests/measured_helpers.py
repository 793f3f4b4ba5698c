"""Shared pieces of the measured-data tests: a simulated trial of the planar 2-link arm at
1 kHz (starting at rest, as a real arm must) and its logs as a robot would record them."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from ilc_pin.config.sections import parse_config
from ilc_pin.experiment import build_experiment
from ilc_pin.trial import Trial

ROOT = Path(__file__).resolve().parent.parent
NAMES = ("joint1", "joint2")


def planar_config(dt: float = 0.001, T: float = 1.0):
    return parse_config({
        "robot": {"source": str(ROOT / "robots" / "planar_2link.urdf"),
                  "gravity": [0.0, -9.81, 0.0]},
        "time": {"dt": dt, "T": T},
        "reference": {"type": "cosine", "amplitude": [0.6, -0.8], "omega": 2 * np.pi / T,
                      "start": [1.0, -1.0]},
        "initial_state": {"velocity": "at_rest"},
        "feedback": {"type": "pd", "Kp": [400.0, 400.0], "Kv": [40.0, 40.0]},
    })


@lru_cache(maxsize=None)
def planar_trial(dt: float = 0.001, T: float = 1.0) -> Trial:
    """Trial 0 (PD feedback, zero feedforward) of the planar arm: the robot's true motion."""
    ex = build_experiment(planar_config(dt, T))
    return ex.runner.run(0, np.zeros((ex.config.time.N, ex.robot.nv)))
