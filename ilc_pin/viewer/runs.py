"""Reading a result folder for replay, and choosing which iterations to show.

The viewer is lenient where `results.load_run` must be strict: it replays every trial that
finished, and stops (with a warning) at the first unreadable trial file instead of failing,
so a run interrupted at any moment can still be watched.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Sequence

import numpy as np
import yaml

from ..errors import ResultsError
from ..results import Run, list_trials, read_trial

log = logging.getLogger(__name__)

#: Words accepted in an iteration list besides trial numbers.
ITERATION_WORDS = ("first", "last", "best", "all")


def load_finished_run(directory: str | Path) -> Run:
    """The config, summary and every readable finished trial of a result folder."""
    directory = Path(directory)
    if not directory.is_dir():
        raise ResultsError(f"result folder {directory} does not exist; give a folder written "
                           "by `ilc-pin run CONFIG --out DIR`")
    config_path = directory / "config.yaml"
    if not config_path.is_file():
        raise ResultsError(f"{directory} is not an ilc-pin result folder: it has no "
                           "config.yaml (give the folder written by `ilc-pin run --out DIR`)")
    try:
        config = yaml.safe_load(config_path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ResultsError(f"cannot read {config_path}: {exc}") from exc
    if not isinstance(config, dict):
        raise ResultsError(f"{config_path} is not a mapping of config sections")
    return Run(directory, config, _summary(directory), _readable_trials(directory))


def _summary(directory: Path) -> dict:
    path = directory / "summary.json"
    try:
        return dict(json.loads(path.read_text())) if path.is_file() else {}
    except (OSError, ValueError) as exc:
        log.warning("ignoring unreadable %s: %s", path, exc)
        return {}


def _readable_trials(directory: Path) -> list:
    trials = []
    for path in list_trials(directory):
        try:
            trials.append(read_trial(path))
        except ResultsError as exc:
            log.warning("%s; replaying the %d trials before it", exc, len(trials))
            break
    if not trials:
        raise ResultsError(f"{directory} has no finished trial to replay (no readable "
                           f"{directory / 'trials' / 'trial_0000.npz'}); the run was stopped "
                           "before its first trial ended: run it again or `--resume` it")
    return trials


def parse_iterations(spec: str | Sequence[int | str] | None, n_trials: int,
                     J: np.ndarray | None = None) -> list[int]:
    """Trial indices from "0,5,last" (or [0, 5, "last"]), in the given order, without repeats.

    Words: first, last (the last finished trial), best (lowest J), all. Default: first and
    last. A number outside 0..n_trials-1 is a ResultsError listing the valid choices.
    """
    if spec is None:
        spec = ["first", "last"]
    tokens = [t.strip() for t in spec.split(",")] if isinstance(spec, str) else list(spec)
    chosen: list[int] = []
    for token in tokens:
        for i in _token_indices(token, n_trials, J):
            if i not in chosen:
                chosen.append(i)
    if not chosen:
        raise ResultsError(f"no iterations chosen; {_valid(n_trials)}")
    return chosen


def _token_indices(token: int | str, n: int, J: np.ndarray | None) -> list[int]:
    word = str(token).strip().lower()
    if word in ("first", "last", "all"):
        return {"first": [0], "last": [n - 1], "all": list(range(n))}[word]
    if word == "best":
        finite = np.where(np.isfinite(J), J, np.inf) if J is not None else np.zeros(n)
        return [int(np.argmin(finite))]
    try:
        i = int(word)
    except ValueError:
        raise ResultsError(f"iteration '{token}' is not a number or word; {_valid(n)}") from None
    if not 0 <= i < n:
        raise ResultsError(f"iteration {i} is out of range; {_valid(n)}")
    return [i]


def _valid(n: int) -> str:
    numbers = "0" if n == 1 else f"0 to {n - 1}"
    return (f"this run has {n} finished trial{'s' if n > 1 else ''}: valid iterations are "
            f"{numbers}, or {', '.join(ITERATION_WORDS)} (comma-separated, e.g. 0,5,last)")
