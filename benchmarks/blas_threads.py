"""CPU time against wall time of learning iterations, BLAS threads limited or not.

OpenBLAS wakes its worker threads for the larger matrix products around a trial (the
reference times the gain, the feedback signal) and they then busy-wait for more work while
the trial runs, so a process burns up to twice the CPU time for the same wall time. The
learning loop limits BLAS to one thread around each trial (`ilc_pin.sim.blas`); updates keep
every thread. This script times trial + norm-optimal update on Panda at N = 8000 (1 kHz,
T = 8 s, configs/noilc/panda_circle_mismatch.yaml without noise), both ways, interleaved
in the same run, and prints wall time, CPU time (all threads of the process) and their
ratio for the trial (target: CPU / wall about 1 with the limit).

    python benchmarks/blas_threads.py [--repeats 5] [--T 8]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import resource
import statistics
import time
from pathlib import Path

import numpy as np
import yaml

from ilc_pin.sim import blas
from ilc_pin.config.sections import parse_config
from ilc_pin.experiment import build_experiment

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "configs" / "noilc" / "panda_circle_mismatch.yaml"


def timed(f) -> tuple[object, float, float]:  # type: ignore[no-untyped-def]
    """(result, wall seconds, CPU seconds of the whole process: every thread)."""
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    start = time.perf_counter()
    out = f()
    wall = time.perf_counter() - start
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    return out, wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--T", type=float, default=8.0, help="trial length [s] (1 kHz)")
    args = parser.parse_args()
    data = yaml.safe_load(CONFIG.read_text())
    data.pop("conditions")
    data["time"]["T"] = args.T
    exp = build_experiment(parse_config(data, CONFIG.parent, CONFIG.name))
    update = exp.loop.phases[0].updates[0]
    N, nv = len(exp.runner.t) - 1, exp.robot.nv
    print(f"BLAS: {blas.describe()}")
    ways = {"BLAS threads unlimited": contextlib.nullcontext,
            "limited around trials (default)": blas.single_thread}
    rows: dict[str, list[tuple[float, float, float, float]]] = {k: [] for k in ways}
    u_ff = np.zeros((N, nv))
    trial = exp.runner.run(0, u_ff)
    du = update.delta(trial)  # warm-up: the compiled paths are built, BLAS threads started
    for i in range(args.repeats):
        for name, limit in ways.items():
            _, w_u, c_u = timed(lambda: update.delta(trial))  # an update first, as in the loop
            with limit():
                trial, w_t, c_t = timed(lambda: exp.runner.run(i, u_ff + 0.1 * du))
            rows[name].append((w_t, c_t, w_u, c_u))
    print(f"Panda, N = {N}; load average {os.getloadavg()[0]:.2f}; medians of {args.repeats}, "
          "interleaved")
    print(f"{'':34s} {'trial wall':>10s} {'CPU':>7s} {'CPU/wall':>8s}   {'update wall':>11s} "
          f"{'CPU':>7s}")
    cpu = {}
    for name, r in rows.items():
        w_t, c_t, w_u, c_u = (statistics.median(x) * 1e3 for x in zip(*r))
        cpu[name] = c_t
        print(f"{name:34s} {w_t:8.1f}ms {c_t:5.1f}ms {c_t / w_t:8.2f}   {w_u:9.1f}ms "
              f"{c_u:5.1f}ms")
    limited, unlimited = cpu["limited around trials (default)"], cpu["BLAS threads unlimited"]
    print(f"trial CPU time, limited / unlimited: {limited / unlimited:.2f} (target < 1; "
          "CPU/wall above 1 without the limit on a quiet machine is the spinning thread)")


if __name__ == "__main__":
    main()
