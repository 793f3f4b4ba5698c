"""Wall time per learning iteration (trial + update) against the bare RK4 cost.

For the paper's 2-link arm (N = 100) and Panda at 1 kHz over 2 s (N = 2000), prints the
time of one learning iteration and its ratio to 4 N bare `pin.aba` calls (the ABA work of
one RK4 trial) timed in the same run on the same model, for both trial loops: the compiled
one (`ilc_pin.sim.fast`, built first if needed) and the Python reference loop. Target: ratio
<= 2.0 on Panda. Also times `ilc-pin reproduce` of Example 1 (target: under 15 s).

    python benchmarks/iteration_speed.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from ilc_pin import build_experiment, load_config
from ilc_pin.sim import fast

ROOT = Path(__file__).resolve().parent.parent
CASES = {"planar 2-link, N = 100": ROOT / "configs/paper/ex1b_law2b.yaml",
         "Panda, 1 kHz, T = 2 s, N = 2000": ROOT / "configs/panda_joint_circle.yaml"}


def bare_aba_time(model: pin.Model, q: np.ndarray, v: np.ndarray, N: int) -> float:
    """Seconds for 4 N pin.aba calls in a plain Python loop (the floor of one RK4 trial)."""
    data = model.createData()
    tau = np.zeros(model.nv)
    start = time.perf_counter()
    for _ in range(4 * N):
        pin.aba(model, data, q, v, tau)
    return time.perf_counter() - start


def iteration_time(config: Path, repeats: int, use_fast: bool) -> tuple[float, float, int]:
    """(median seconds per learning iteration, median bare-ABA seconds, N)."""
    exp = build_experiment(load_config(config))
    runner, loop = dataclasses.replace(exp.runner, use_fast=use_fast), exp.loop
    N = len(runner.t) - 1
    u_ff = np.zeros((N, exp.robot.nv))
    iters, bare = [], []
    for i in range(repeats):
        start = time.perf_counter()
        trial = runner.run(i, u_ff)
        for update in loop.phases[0].updates:
            u_ff = u_ff + update.delta(trial)
        iters.append(time.perf_counter() - start)
        bare.append(bare_aba_time(exp.plant.robot.model, runner.q0, runner.v0, N))
    return float(np.median(iters)), float(np.median(bare)), N


def reproduce_time() -> float:
    out = Path(tempfile.mkdtemp())
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "ilc_pin", "reproduce", "--out", str(out), "--quiet"],
                   check=True, stdout=subprocess.DEVNULL)
    elapsed = time.perf_counter() - start
    shutil.rmtree(out)
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    loops = {"python": False}
    if fast.available():
        loops = {"fast": True, "python": False}
    else:
        print("compiled loop unavailable (see the log): timing the Python loop only")
    print(f"{'case':34s} {'loop':>6s} {'N':>5s} {'iteration [ms]':>15s} {'4N aba [ms]':>12s} "
          f"{'ratio':>6s}")
    for name, config in CASES.items():
        for loop_name, use_fast in loops.items():
            it, bare, N = iteration_time(config, args.repeats, use_fast)
            print(f"{name:34s} {loop_name:>6s} {N:5d} {1e3 * it:15.2f} {1e3 * bare:12.2f} "
                  f"{it / bare:6.2f}")
    print(f"ilc-pin reproduce (all configs in configs/paper/): {reproduce_time():.1f} s")


if __name__ == "__main__":
    main()
