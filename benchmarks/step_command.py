"""Time a whole `ilc-pin step CONFIG --session DIR --measured LOG` process: what a robot
user waits between two trials, start-up and imports included.

Each repeat starts a session (not timed), a simulated robot the learner does not know
(tests/robot_loop.py) plays its first command, its 500 Hz log is written as CSV, and the
step that reads it, updates and writes the next command is timed, interleaved with a
baseline process that only imports numpy and pinocchio (the floor of any step). Prints the
medians and their ratio.

    python benchmarks/step_command.py [--config configs/robot/panda_torque_circle.yaml]
        [--repeats 7] [--lowpass HZ]

--lowpass sets measurement.lowpass_hz in a copy of the config (the filtered path).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from ilc_pin.io.logwriters import write_csv  # noqa: E402
from robot_loop import Robot  # noqa: E402

BASELINE = [sys.executable, "-c", "import numpy, pinocchio"]


def timed(argv: list[str]) -> float:
    """Wall time [s] of a whole process."""
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path,
                        default=ROOT / "configs" / "robot" / "panda_torque_circle.yaml")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--lowpass", type=float, metavar="HZ")
    args = parser.parse_args()
    data = yaml.safe_load(args.config.read_text())
    if args.lowpass is not None:
        data.setdefault("measurement", {})["lowpass_hz"] = args.lowpass
    robot = Robot(data)
    tmp = Path(tempfile.mkdtemp())
    try:
        config, session = tmp / args.config.name, tmp / "session"
        config.write_text(yaml.safe_dump(data, sort_keys=False))
        step = [sys.executable, "-m", "ilc_pin", "step", str(config), "--session", str(session)]
        steps, baselines = [], []
        for k in range(args.repeats):
            shutil.rmtree(session, ignore_errors=True)  # each time trial 0 and its update:
            timed(step)  # the first command (a session stops once it converges)
            _, log = robot.play(session / "command.npz")
            csv = write_csv(tmp / f"trial{k}.csv", log)
            baselines.append(timed(BASELINE))
            steps.append(timed(step + ["--measured", str(csv)]))
    finally:
        shutil.rmtree(tmp)
    s, b = float(np.median(steps)), float(np.median(baselines))
    print(f"{args.config.name} (lowpass_hz {args.lowpass}), {args.repeats} repeats, load "
          f"{os.getloadavg()[0]:.2f}:")
    print(f"  whole `ilc-pin step --measured` process: {1e3 * s:.0f} ms (median; "
          f"min {1e3 * min(steps):.0f}, max {1e3 * max(steps):.0f})")
    print(f"  baseline `python -c 'import numpy, pinocchio'`: {1e3 * b:.0f} ms")
    print(f"  ratio step / baseline: {s / b:.2f}")


if __name__ == "__main__":
    main()
