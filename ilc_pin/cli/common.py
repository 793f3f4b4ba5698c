"""What every subcommand shares: printing that survives a closed stdout, progress lines."""

from __future__ import annotations

import os
import sys
from typing import TYPE_CHECKING, Callable

if TYPE_CHECKING:
    from ilc_pin.loop import Progress

Echo = Callable[[str], None]


def echo_until_closed() -> Echo:
    """print, but a closed stdout (`ilc-pin run ... | head`) silences it instead of
    stopping the run."""
    state = {"open": True}

    def echo(line: str) -> None:
        if state["open"]:
            try:
                print(line, flush=True)
            except BrokenPipeError:
                state["open"] = False
                sys.stdout = open(os.devnull, "w")  # noqa: SIM115 (lives as long as the process)
    return echo


def progress_line(p: Progress) -> str:
    """One line per finished trial: index, J, best J, elapsed time (and w_min, phase)."""
    import numpy as np  # here, not at the top: building the parser must stay light

    t = p.trial
    J = f"{t.J:.4e}" if t.J == t.J else "diverged"
    phase = f"  [{p.phase}]" if p.phase != "tracking" else ""
    w = t.extra.get("manipulability")
    manip = f"  w_min = {np.nanmin(w):.3g}" if w is not None and np.isfinite(w).any() else ""
    note = f"  ({p.note})" if p.note else ""
    if t.purpose == "probe":
        note += "  (probe)"
    return (f"iter {t.index:3d}  J = {J:>11}  best = {p.best_J:.4e}  "
            f"t = {p.elapsed:6.2f} s{manip}{phase}{note}")


def fmt_J(x: float | None) -> str:
    return "not finite" if x is None else f"{x:.4e}"
