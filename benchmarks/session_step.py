"""Time one `ilc-pin step` of each shipped robot config (configs/robot/), in-process.

For each config: start a session, let a simulated robot the learner does not know
(inertia +20 %, joint friction, servo gains 20 % off; tests/robot_loop.py) play the
command, write its 500 Hz log as CSV, then time opening the session again (what each
`ilc-pin step` process does first: build the experiment and the safety gate; with
`linearize: prediction` the frozen linearization is read from the session folder) and
`Session.step(csv)`, split into reading and aligning the log, the learning update, the
safety gate's prediction and the committed write. Each config runs with both values of
the norm-optimal `linearize` option. Prints medians over the repeats.

    python benchmarks/session_step.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from ilc_pin.config.sections import Config, load_config  # noqa: E402
from ilc_pin.io.logwriters import write_csv  # noqa: E402
from ilc_pin.session.session import Session  # noqa: E402
from robot_loop import Robot  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    for path in sorted((ROOT / "configs" / "robot").glob("*.yaml")):
        data = yaml.safe_load(path.read_text())
        robot = Robot(data)
        for mode in ("last_trial", "prediction"):
            cfg = load_config(path, [f"learning.updates[0].linearize={mode}"])
            times = step_times(cfg, robot, args.repeats)
            N = int(round(data["time"]["T"] / data["time"]["dt"]))
            parts = ", ".join(f"{k} {1e3 * float(np.median(v)):.0f} ms" for k, v in times.items())
            print(f"{path.name} (N = {N}, {mode}): {parts}", flush=True)


def step_times(cfg: Config, robot: Robot, repeats: int) -> dict[str, list[float]]:
    times: dict[str, list[float]] = {"first open": [], "open": [], "whole step": [],
                                     "read + align": [], "update": [], "safety gate": []}
    for r in range(repeats):
        tmp = Path(tempfile.mkdtemp())
        try:
            t0 = time.perf_counter()
            session = Session(cfg, tmp / "s")
            times["first open"].append(time.perf_counter() - t0)
            session.step()
            _, log = robot.play(tmp / "s" / "command.npz")
            csv = write_csv(tmp / f"trial{r}.csv", log)
            t0 = time.perf_counter()
            session = Session(cfg, tmp / "s")  # a new `ilc-pin step` process
            times["open"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            res = session.step(csv)
            times["whole step"].append(time.perf_counter() - t0)
            assert res.command is not None
            # the parts, once more on the recorded trial
            from ilc_pin.io.measured import read_measured
            t0 = time.perf_counter()
            lg = read_measured(csv, session.names)
            trial, _ = session.measured.trial(0, np.zeros_like(res.trial.u_ff), lg)
            times["read + align"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            _, u = session.loop.next_input([trial])
            times["update"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            session.gate.gate(u, trial, trial.u_ff)
            times["safety gate"].append(time.perf_counter() - t0)
        finally:
            shutil.rmtree(tmp)
    return times

if __name__ == "__main__":
    main()
