"""ilc_pin: iterative learning control for any URDF robot arm, on Pinocchio.

    from ilc_pin import load_config, build_experiment, load_run
    cfg = load_config("configs/paper/ex1b_law2b.yaml")
    summary = build_experiment(cfg).loop.run("runs/ex1b", cfg.resolved())
    run = load_run("runs/ex1b")          # run.trials[i].q, .e, .u_ff, ...

Importing ilc_pin does not import meshcat, matplotlib or any browser library. The names
below load on first use (PEP 562), so `ilc-pin --help` and the command line's parser do
not pay for numpy or Pinocchio.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ._version import __version__

#: Public name -> the module (below ilc_pin) that defines it. A new public name goes here
#: (and in the TYPE_CHECKING imports below), not in an import at the top.
_EXPORTS = {
    "Config": "config", "load_config": "config", "parse_config": "config",
    "ConfigError": "errors", "IlcError": "errors", "LinearizationError": "errors",
    "MeasuredDataError": "errors", "ResultsError": "errors", "RobotError": "errors",
    "Experiment": "experiment", "build_experiment": "experiment",
    "Command": "external", "run_external": "external",
    "MeasuredLog": "measured", "read_measured": "measured",
    "Run": "results", "load_run": "results",
    "Robot": "robot", "known_robot_names": "robot", "load_robot": "robot",
    "Trial": "trial", "tracking_cost": "trial",
}

if TYPE_CHECKING:
    from .config import Config, load_config, parse_config
    from .errors import (ConfigError, IlcError, LinearizationError, MeasuredDataError,
                         ResultsError, RobotError)
    from .experiment import Experiment, build_experiment
    from .external import Command, run_external
    from .measured import MeasuredLog, read_measured
    from .results import Run, load_run
    from .robot import Robot, known_robot_names, load_robot
    from .trial import Trial, tracking_cost


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'ilc_pin' has no attribute '{name}'")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


__all__ = [*sorted(_EXPORTS), "__version__"]
