"""`ilc-pin check` at real sizes: Panda at 1 kHz over 2 s (N = 2000, N nv = 14000).

Times the whole prediction (reference trial, linearization along it, the linear model's
learning loop iterated in O(N) per iteration) for the joint-circle template with
norm-optimal ILC and for configs/panda_joint_circle.yaml with law 2.b, and prints the
predicted trials next to those a real run needs. Target: a verdict in seconds.

    python benchmarks/check_real_size.py [--run]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import yaml

from ilc_pin.check import check
from ilc_pin.config.sections import load_config, parse_config
from ilc_pin.experiment import build_experiment

ROOT = Path(__file__).resolve().parent.parent


def template(robot: str) -> object:
    data = yaml.safe_load((ROOT / "configs/templates/joint_circle.yaml").read_text())
    data["robot"]["source"] = robot
    return parse_config(data)


CASES = {
    "Panda, joint_circle template (norm-optimal)": lambda: template("panda"),
    "Panda, panda_joint_circle.yaml (law 2.b)": lambda: load_config(
        ROOT / "configs/panda_joint_circle.yaml"),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", action="store_true", help="also run the learning loop")
    args = parser.parse_args()
    for name, make in CASES.items():
        cfg = make()
        t0 = time.perf_counter()
        exp = build_experiment(cfg)
        t1 = time.perf_counter()
        [result] = check(exp)
        t2 = time.perf_counter()
        print(f"{name}: N nv = {cfg.time.N * exp.robot.nv}; build {t1 - t0:.2f} s, "
              f"check {t2 - t1:.2f} s; {result.verdict}")
        if args.run:
            with tempfile.TemporaryDirectory() as tmp:
                summary = exp.loop.run(Path(tmp) / "run", exp.resolved_config)
            print(f"  run: {summary['stop_reason']} after {summary['iterations']} iterations")


if __name__ == "__main__":
    main()
