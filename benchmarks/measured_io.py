"""Reading and aligning measured trials: read time per format, alignment time, and how well
start and delay are recovered.

A UR5 trial (configs/ur5_joint_circle.yaml started at rest, 1 kHz, T = 2 s, feedback only) is
logged as a robot would log it (500 Hz, 0.1 ms jitter, 0.3 s lead-in, a 2-sample delay,
1e-4 rad noise, positions and velocities); the log is written in every format and read back
(median of `--repeats` reads, the first read, with its imports, excluded), and aligned for
`--seeds` noise/jitter seeds: the delay error with command stamps, the start error found by
cross-correlation without them (both in samples of the 1 kHz grid), and the position error
of the aligned trial (max over samples and joints, rad).

    python benchmarks/measured_io.py [--repeats 5] [--seeds 10]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from ilc_pin import build_experiment, parse_config
from ilc_pin.io.alignment import align
from ilc_pin.io.logwriters import write_bag, write_csv, write_npz
from ilc_pin.io.measured import read_measured
from ilc_pin.io.recording import record

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "configs" / "ur5_joint_circle.yaml"


def timed(f, repeats: int) -> float:
    f()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seeds", type=int, default=10)
    args = parser.parse_args()
    data = yaml.safe_load(CONFIG.read_text())
    data["initial_state"] = {"velocity": "at_rest"}
    cfg = parse_config(data, CONFIG.parent)
    ex = build_experiment(cfg)
    trial = ex.runner.run(0, np.zeros((cfg.time.N, ex.robot.nv)))
    names = tuple(ex.robot.joint_names)
    log = record(trial, names, velocity=True, t0=1.7658e9, seed=0)
    print(f"log: {len(log.t)} samples x {len(names)} joints (q, v), "
          f"{log.t[-1] - log.t[0]:.2f} s at {log.rate_hz:.0f} Hz")
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        paths = {"CSV": write_csv(d / "t.csv", log), "NPZ": write_npz(d / "t.npz", log),
                 "ROS 1 .bag": write_bag(d / "t.bag", log, "ros1"),
                 "ROS 2 sqlite3": write_bag(d / "s", log, "sqlite3"),
                 "ROS 2 MCAP": write_bag(d / "m", log, "mcap")}
        for name, path in paths.items():
            dt = timed(lambda: read_measured(path, names), args.repeats)
            print(f"read {name:14s} {dt * 1e3:7.1f} ms")
    t, q_ref = trial.t, trial.r[:, :ex.robot.nv]
    dt = timed(lambda: align(log, t, q_ref, cfg.measurement, q_pred=trial.q), args.repeats)
    print(f"align (command stamps, estimated velocity) {dt * 1e3:.1f} ms")
    bare = dataclasses.replace(log, command_t0=None, v=None)
    dt = timed(lambda: align(bare, t, q_ref, cfg.measurement, q_pred=trial.q), args.repeats)
    print(f"align (start by cross-correlation)        {dt * 1e3:.1f} ms")
    dT = cfg.time.dt
    delay_err, start_err, q_err = [], [], []
    for seed in range(args.seeds):
        lg = record(trial, names, seed=seed, t0=1.7658e9)
        q, _, _, a = align(lg, t, q_ref, cfg.measurement, q_pred=trial.q)
        delay_err.append(abs(a.delay - 2 * dT) / dT)
        *_, b = align(dataclasses.replace(lg, command_t0=None), t, q_ref, cfg.measurement,
                      q_pred=trial.q)
        start_err.append(abs(b.start - (lg.command_t0 + 2 * dT)) / dT)
        q_err.append(np.abs(q - np.vstack([trial.q[:1], trial.q[:1], trial.q[:-2]])).max())
    print(f"delay error, command stamps: max {max(delay_err):.3f} samples over {args.seeds} seeds")
    print(f"start error, cross-correlation: max {max(start_err):.3f} samples")
    print(f"aligned q error: max {max(q_err):.2e} rad (noise std 1e-4 rad)")


if __name__ == "__main__":
    main()
