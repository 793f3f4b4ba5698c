"""How much memory and disk one trial takes, estimated before a run starts, and the budget
a run must stay within unless the user raises it.

A trial file holds, per sample, t, q (nq), v (nv), u_ff, u_fb, u (nv each), y, r, e (ny = 2 m
each) and the extra series (manipulability of task-space runs, the true state under
non-ideal conditions), as float64:

    disk per trial = 8 B * ((N+1) (1 + nq + nv + 3 ny + extras) + 3 N nv)

While learning, the process holds the trial being simulated, the last trial and the
learning update's per-sample matrices; measured peaks (benchmarks/loop_memory.py) stay
below MEMORY_FACTOR times the trial's size, which is the memory estimate. Memory does not
grow with the number of iterations (the loop keeps only the last trial).

Defaults: DEFAULT_MEMORY_MB of memory and DEFAULT_DISK_MB per trial file; `ilc-pin run
--max-memory MB --max-disk MB` (or `run_config(max_memory_mb=..., max_disk_mb=...)`) raises
or lowers them.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ilc_pin.errors import ConfigError

if TYPE_CHECKING:
    from ilc_pin.config.sections import Config
    from ilc_pin.model.robot import Robot

log = logging.getLogger(__name__)

#: Default budget per trial [MB = 1e6 bytes].
DEFAULT_MEMORY_MB = 2000.0
DEFAULT_DISK_MB = 1000.0
#: Peak memory of learning, as a multiple of one trial's arrays (measured up to ~8).
MEMORY_FACTOR = 10.0


@dataclass(frozen=True)
class Estimate:
    """Per trial: bytes of its arrays (= its file), memory and disk [MB]; `what` says
    which sizes it came from."""

    trial_bytes: int
    memory_mb: float
    disk_mb: float
    what: str


def estimate(N: int, nq: int, nv: int, ny: int, extra_columns: float = 0.0,
             extra_arrays: int = 0) -> Estimate:
    """The estimate for N samples, nq, nv joints, ny output columns and `extra_columns`
    further per-sample series in `extra_arrays` arrays."""
    doubles = (N + 1) * (1 + nq + nv + 3 * ny + extra_columns) + 3 * N * nv
    size = int(8 * doubles) + 240 * (13 + extra_arrays)  # + each array's archive headers
    what = f"N = {N} samples, nq = {nq}, nv = {nv}, {ny} output columns"
    return Estimate(size, MEMORY_FACTOR * size / 1e6, size / 1e6, what)


def estimate_for(cfg: Config, robot: Robot) -> Estimate:
    """The estimate for a config and its (learner's) robot, before anything is built."""
    task = cfg.output.type == "task"
    ny = 2 * (len(cfg.output.axes) if task else robot.nv)
    extras = (1.125 if task else 0.0) + (robot.nq + robot.nv if cfg.conditions else 0.0)
    arrays = 2 * task + 2 * (cfg.conditions is not None)
    return estimate(cfg.time.N, robot.nq, robot.nv, ny, extras, arrays)


def check(est: Estimate, max_memory_mb: float | None = None, max_disk_mb: float | None = None,
          iterations: int | None = None, out_dir: Path | None = None) -> None:
    """`ConfigError` if the estimate is over the budget (None: the default), saying the
    estimate and how to raise the budget. Warns if the whole run (iterations + 1 trial
    files) may not fit on the disk of out_dir."""
    mem = DEFAULT_MEMORY_MB if max_memory_mb is None else max_memory_mb
    disk = DEFAULT_DISK_MB if max_disk_mb is None else max_disk_mb
    over = []
    if est.memory_mb > mem:
        over.append(f"about {est.memory_mb:.0f} MB of memory per trial (budget {mem:.0f} MB, "
                    "raise it with --max-memory MB)")
    if est.disk_mb > disk:
        over.append(f"about {est.disk_mb:.0f} MB of disk per trial file (budget "
                    f"{disk:.0f} MB, raise it with --max-disk MB)")
    if over:
        raise ConfigError(
            f"this run is too big: {est.what} need {' and '.join(over)}. Shorten the trial "
            "(a larger time.dt or a shorter time.T), or raise the budget if the machine has "
            "the room (run_config(max_memory_mb=..., max_disk_mb=...) in Python)")
    if iterations is not None and out_dir is not None:
        total = est.disk_mb * (iterations + 1)
        free = _free_mb(out_dir)
        if free is not None and total > free:
            log.warning("the whole run (up to %d trial files of %.0f MB) may need %.0f MB "
                        "but %s has %.0f MB free", iterations + 1, est.disk_mb, total,
                        out_dir, free)


def _free_mb(path: Path) -> float | None:
    for p in [path, *path.absolute().parents]:
        if p.exists():
            try:
                st = os.statvfs(p)  # shutil.disk_usage's free, without importing shutil
                return st.f_bavail * st.f_frsize / 1e6
            except OSError:
                return None
    return None
