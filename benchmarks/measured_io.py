"""Reading and aligning measured trials: read time per format, alignment time, and how well
start and delay are recovered.

A UR5 trial (configs/ur5_joint_circle.yaml started at rest, 1 kHz, T = 2 s, feedback only) is
logged as a robot would log it (500 Hz, 0.1 ms jitter, 0.3 s lead-in, a 2-sample delay,
1e-4 rad noise, positions and velocities); the log is written in every format and read back
(median of `--repeats` reads, the first read, with its imports, excluded), and aligned for
`--seeds` noise/jitter seeds: the delay error with command stamps, the start error found by
cross-correlation without them (both in samples of the 1 kHz grid), and the position error
of the aligned trial (max over samples and joints, rad).

A long log (`--long-rows`, default 2e6 rows of t, q_joint1, q_joint2 at 1 kHz, ~90 MB: a
33-minute log) is read in a fresh process twice: at the default size budget (refused before
parsing; the time to the refusal) and with the budget raised to fit it (time and peak RSS of
the whole process, imports included: VmHWM, Linux; the arrays are 2e6 x 3 x 8 B = 48 MB),
then also aligned onto a 1 s trial whose start the log gives (command_t0 = 1000 s: the log
is cut to the trial window before it is resampled).

A long MCAP bag (`--long-bag`, default 1e5 JointState messages of 6 joints with position,
velocity and effort, ~28 MB) is read the same way (time and peak RSS).

    python benchmarks/measured_io.py [--repeats 5] [--seeds 10] [--long-rows 2000000]
                                     [--long-bag 100000]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import subprocess
import sys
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


READ_ONE = """
import sys, time
t0 = time.perf_counter()
from ilc_pin.errors import MeasuredDataError
from ilc_pin.io.measured import read_measured
names = tuple(sys.argv[4].split(","))
try:
    m = read_measured(sys.argv[1], names, max_mb=float(sys.argv[2]))
    what = f"read {m.q.shape[0]} samples"
    if sys.argv[3] == "align":
        import numpy as np
        from ilc_pin.io.alignment import align
        from ilc_pin.config.sections import MeasurementCfg
        t = np.arange(1001) * 1e-3  # a 1 s trial at 1 kHz, started at log time 1000 s
        q_ref = np.column_stack([np.sin(1000 + t), np.cos(1000 + t)])
        t1 = time.perf_counter()
        align(m, t, q_ref, MeasurementCfg())
        what += f", aligned a 1 s trial in {time.perf_counter() - t1:.2f} s"
except MeasuredDataError as exc:
    what = f"refused: {str(exc)[:70]}..."
peak = next(line for line in open("/proc/self/status") if line.startswith("VmHWM"))
print(f"{time.perf_counter() - t0:.2f} s, peak RSS {int(peak.split()[1]) / 1024:.0f} MB: {what}")
"""


def long_log(rows: int) -> None:
    """Write a long CSV log and read it in fresh processes (at the default budget, raised)."""
    from ilc_pin.io.measured import MAX_LOG_MB

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "long.csv"
        t = np.arange(rows) * 1e-3
        with path.open("w") as f:
            f.write("# command_t0: 1000.0\nt,q_joint1,q_joint2\n")
            np.savetxt(f, np.column_stack([t, np.sin(t) + 1e-9, np.cos(t) + 1e-9]),
                       fmt="%.15g", delimiter=",")
        mb = path.stat().st_size / 1e6
        print(f"long log: {rows} rows, {mb:.1f} MB")
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        for budget, then in ((MAX_LOG_MB, ""), (2 * mb, ""), (2 * mb, "align")):
            out = subprocess.run([sys.executable, "-c", READ_ONE, str(path), str(budget), then,
                                  "joint1,joint2"],
                                 capture_output=True, text=True, env=env, check=True).stdout
            print(f"  budget {budget:.0f} MB: {out.strip()}")


def long_bag(messages: int) -> None:
    """Write a long MCAP bag and read it in a fresh process."""
    from ilc_pin.io.rosbag import write_bag as write_joint_states

    with tempfile.TemporaryDirectory() as tmp:
        t = 1.0 + np.arange(messages) * 1e-3
        q = np.column_stack([np.sin(t + j) for j in range(6)])
        names = [f"j{j}" for j in range(6)]
        path = write_joint_states(Path(tmp) / "bag", t, q, names, v=q, u=q, storage="mcap")
        mb = sum(p.stat().st_size for p in path.iterdir()) / 1e6
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        out = subprocess.run([sys.executable, "-c", READ_ONE, str(path), str(4 * mb), "",
                              ",".join(names)],
                             capture_output=True, text=True, env=env, check=True).stdout
        print(f"long MCAP bag: {messages} messages x 6 joints (q, v, u), {mb:.1f} MB: "
              f"{out.strip()}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--long-rows", type=int, default=2_000_000)
    parser.add_argument("--long-bag", type=int, default=100_000)
    args = parser.parse_args()
    if args.long_rows:
        long_log(args.long_rows)
    if args.long_bag:
        long_bag(args.long_bag)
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
