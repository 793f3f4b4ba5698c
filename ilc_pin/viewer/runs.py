"""Reading a result folder for replay, and choosing which iterations to show.

The viewer is lenient where `results.load_run` must be strict: it replays every trial that
finished, and stops (with a warning) at the first unreadable trial file instead of failing,
so a run interrupted at any moment can still be watched.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ilc_pin.errors import ResultsError
from ilc_pin.store.results import Run, load_run

log = logging.getLogger(__name__)

#: Words accepted in an iteration list besides trial numbers.
ITERATION_WORDS = ("first", "last", "best", "all")


def load_finished_run(directory: str | Path) -> Run:
    """The config, summary and every readable finished trial of a result folder."""
    run = load_run(directory, readable_only=True)
    if not run.trials:
        directory = Path(directory)
        raise ResultsError(f"{directory} has no finished trial to replay (no readable "
                           f"{directory / 'trials' / 'trial_0000.npz'}); the run was stopped "
                           "before its first trial ended: run it again or `--resume` it")
    return run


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
