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

from ilc_pin._version import __version__

#: Public name -> the module (below ilc_pin) that defines it. A new public name goes here
#: (and in the TYPE_CHECKING imports below), not in an import at the top.
_EXPORTS = {
    "Config": "config.sections", "load_config": "config.sections",
    "parse_config": "config.sections",
    "ConfigError": "errors", "IlcError": "errors", "LinearizationError": "errors",
    "MeasuredDataError": "errors", "ResultsError": "errors", "RobotError": "errors",
    "Experiment": "experiment", "build_experiment": "experiment",
    "Command": "session.external", "run_external": "session.external",
    "Session": "session.session",
    "MeasuredLog": "io.measured", "read_measured": "io.measured",
    "Run": "store.results", "load_run": "store.results",
    "Robot": "model.robot", "known_robot_names": "model.registry", "load_robot": "model.robot",
    "Trial": "trial", "tracking_cost": "trial",
    "run_config": "learn",
}

if TYPE_CHECKING:
    from ilc_pin.config.sections import Config, load_config, parse_config
    from ilc_pin.errors import (ConfigError, IlcError, LinearizationError, MeasuredDataError,
                                ResultsError, RobotError)
    from ilc_pin.experiment import Experiment, build_experiment
    from ilc_pin.session.external import Command, run_external
    from ilc_pin.io.measured import MeasuredLog, read_measured
    from ilc_pin.store.results import Run, load_run
    from ilc_pin.model.registry import known_robot_names
    from ilc_pin.model.robot import Robot, load_robot
    from ilc_pin.learn import run_config
    from ilc_pin.session.session import Session
    from ilc_pin.trial import Trial, tracking_cost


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
