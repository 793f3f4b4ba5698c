"""Sweeps: many configs from one base (grids, lists, seeded random samples, Monte Carlo
over model mismatch), run in parallel on Dask or local processes (`ilc-pin sweep`)."""

from ilc_pin.sweep.backends import SweepError, make_backend
from ilc_pin.sweep.runner import SweepProgress, Task, run_sweep, run_tasks
from ilc_pin.sweep.spec import Member, Sweep, load_sweep, parse_sweep

__all__ = ["Member", "Sweep", "SweepError", "SweepProgress", "Task", "load_sweep",
           "make_backend", "parse_sweep", "run_sweep", "run_tasks"]
