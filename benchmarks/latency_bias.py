"""How far the tool's J and its start/delay estimates are from the arm's, when the logger lags.

The case of issue 22: the Panda torque-channel config (configs/robot/panda_torque_circle.yaml,
norm-optimal ILC), played by a simulated arm the learner does not know (inertia +20 %,
joint friction; tests/robot_loop.py), logged at 500 Hz by a logger whose samples lag the
arm by 4 ms (4 samples of the 1 kHz grid), with a 0.3 s lead-in, stamps on the trial's own
clock (t = 0 when the command starts) and no command stamps. Each step goes through
`Session.step` with the log written as NPZ, in three settings:

- auto:     `measurement.start: auto` (the start is found from the motion);
- start 0:  `measurement.start: 0` (the stamps are the trial's clock), no latency given;
- latency:  `measurement.start: 0, measurement.latency: 0.004`.

and, as a check of the estimator itself, `start 0` once more on an arm that is exactly
the learner's model ("exact arm": there the only lag left is the logger's 4 ms).

Per trial it prints the tool's J, the arm's true J (the simulated arm's own trial), their
ratio, and the estimate the tool made: the start found (auto; its bias against the
arm's true 4 ms is start - 0.004 s) or the delay estimated beyond the given start and
latency (true: 4 ms without the latency, 0 with it). Every estimate is made against the
learner's own prediction of that trial.

    python benchmarks/latency_bias.py [--steps 6]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from robot_loop import Robot

from ilc_pin.io.logwriters import write_log
from ilc_pin.session.session import Session

LAG = 0.004  # [s] the logger's lag behind the arm
LEAD_IN = 0.3  # [s]
SETTINGS = {"auto": {}, "start 0": {"start": 0.0},
            "latency": {"start": 0.0, "latency": LAG}, "start 0, exact arm": {"start": 0.0}}


class ExactRobot(Robot):
    """The arm is the learner's own model (no inertia, friction or servo error)."""

    def __init__(self, data: dict) -> None:
        from ilc_pin.config.sections import parse_config
        from ilc_pin.experiment import build_experiment

        self.experiment = build_experiment(parse_config(data))
        self.names = self.experiment.robot.joint_names
        self.trials = 0


def run(name: str, measurement: dict, steps: int, folder: Path) -> list[dict]:
    data = yaml.safe_load((ROOT / "configs" / "robot" / "panda_torque_circle.yaml").read_text())
    data["measurement"] = measurement
    slug = name.replace(" ", "_").replace(",", "")
    cfg = folder / f"{slug}.yaml"
    cfg.write_text(yaml.safe_dump(data, sort_keys=False))
    robot = ExactRobot(data) if "exact" in name else Robot(data)
    directory = folder / f"session_{slug}"
    Session(cfg, directory).step()
    rows = []
    for i in range(steps):
        true, log = robot.play(directory / "command.npz", delay_samples=round(LAG / 0.001),
                               lead_in=LEAD_IN, t0=-LEAD_IN)
        log = dataclasses.replace(log, command_t0=None)  # no command stamps
        path = write_log(folder / f"{slug}_{i}.npz", log)
        res = Session(cfg, directory).step(path)
        a = res.alignment or {}
        estimate = (a["start"] - LAG if a["method"] == "cross_correlation"
                    else a["delay"] - (0.0 if measurement.get("latency") else LAG))
        rows.append({"trial": i, "J": res.trial.J, "true_J": true.J, "method": a["method"],
                     "start": a["start"], "delay": a["delay"], "bias": estimate,
                     "marked": res.from_motion, "stop": res.stop_reason})
        if res.command is None:
            break
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=6)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for name, measurement in SETTINGS.items():
            rows = run(name, measurement, args.steps, Path(tmp))
            print(f"\n{name}: measurement {measurement or '(defaults)'!s}")
            print("trial  tool J      arm's J     tool/arm  method             start [ms]  "
                  "delay [ms]  bias [ms]  marked  stop")
            for r in rows:
                print(f"{r['trial']:5d}  {r['J']:.3e}   {r['true_J']:.3e}   "
                      f"{r['J'] / r['true_J']:8.3f}  {r['method']:<18} "
                      f"{1e3 * r['start']:10.3f}  {1e3 * r['delay']:10.3f}  "
                      f"{1e3 * r['bias']:9.3f}  {r['marked']!s:<6}  {r['stop']}")
            bias = np.array([r["bias"] for r in rows])
            print(f"bias of the estimate over {len(rows)} trials: mean {1e3 * bias.mean():.3f} "
                  f"ms, range {1e3 * bias.min():.3f} to {1e3 * bias.max():.3f} ms")


if __name__ == "__main__":
    main()
