"""Make the example recorded trials in examples/recorded/ with the project's own simulation.

The robot of a config (default: the UR5 on its position interface,
configs/robot/ur5_position_circle.yaml; a config that does not start at rest is started at
rest, as a real arm is) plays its first command (zero learned signal: the reference itself
for the position channel); the simulated trial is then logged as a real arm's controller
would log it: joint positions at 500 Hz with 0.1 ms time-stamp jitter, 0.3 s at rest before
the command starts, the motion 2 samples (2 ms) late, 1e-4 rad noise, log times in Unix
seconds (the command starts at 1765800000.3 s). The same log is written in every supported
format:

    trial.csv            CSV (a "# command_t0:" line, then t,q_<joint>,... rows)
    trial.npz            NPZ (t, q, joint_names, command_t0)
    trial.bag            ROS 1 bag, sensor_msgs/JointState on /joint_states and the
                         command's start, a std_msgs/Header on /ilc_pin/command_start
                         (bz2 chunks)
    trial_sqlite3/       ROS 2 bag folder, sqlite3 storage (trial_sqlite3.db3), same topics
    trial_mcap/          ROS 2 bag folder, MCAP storage (trial_mcap.mcap, zstd chunks)

Run from the repository root:  python examples/make_recorded_trials.py [--config C] [--out D]
Deterministic (fixed seed): running it again gives the same samples.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import numpy as np
import yaml

from ilc_pin import build_experiment, parse_config
from ilc_pin.io.logwriters import write_bag, write_csv, write_npz
from ilc_pin.io.recording import record

HERE = Path(__file__).resolve().parent
EPOCH = 1_765_800_000.0  # log time of the first sample [s since 1970]: 2025-12-15 12:00 UTC
SETTINGS = dict(rate_hz=500.0, jitter=1e-4, lead_in=0.3, delay_samples=2, noise_std=1e-4,
                tail=0.2, seed=10, t0=EPOCH)


def make(config: Path, out: Path) -> list[Path]:
    data = yaml.safe_load(config.read_text())
    data.setdefault("initial_state", {})["velocity"] = "at_rest"  # at rest in the lead-in
    cfg = parse_config(data, config.resolve().parent, str(config))
    ex = build_experiment(cfg)
    trial = ex.runner.run(0, np.zeros((cfg.time.N, ex.robot.nv)))
    names = tuple(ex.robot.joint_names)
    log = record(trial, names, **SETTINGS)
    out.mkdir(parents=True, exist_ok=True)
    for old in ("trial_sqlite3", "trial_mcap"):
        shutil.rmtree(out / old, ignore_errors=True)
    return [write_csv(out / "trial.csv", log), write_npz(out / "trial.npz", log),
            write_bag(out / "trial.bag", log, "ros1", compress=True),
            write_bag(out / "trial_sqlite3", log, "sqlite3"),
            write_bag(out / "trial_mcap", log, "mcap", compress=True)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path,
                        default=HERE.parent / "configs" / "robot" / "ur5_position_circle.yaml")
    parser.add_argument("--out", type=Path, default=HERE / "recorded")
    args = parser.parse_args()
    for path in make(args.config, args.out):
        size = sum(p.stat().st_size for p in path.rglob("*")) if path.is_dir() else (
            path.stat().st_size)
        print(f"{path}  {size / 1024:.0f} kB")


if __name__ == "__main__":
    main()
