"""Learning on the simulated FR3 through libfranka: both FR3 configs, norm-optimal ILC and
law 2.b, every trial played by franky-sim (MuJoCo) through pylibfranka.

Prints per run: J of every trial, the trials to J < 1e-6 rad^2 (goal for norm-optimal:
within 5), the fraction of the 1 kHz samples recorded (goal: 100 %), the wall time per
trial (the move to q0, the trial itself, and the whole iteration with the learning update),
and the per-tick time of the Python callback from the state read to the command handed to
libfranka over every tick of every trial (median, p99, p99.9; goal p99.9 <= 200 us). A trial that missed more than
plant.franka.max_missed_run consecutive cycles is played again (counted, and its samples
and ticks included in the figures).

The simulator and this script must share a loopback-only network namespace:

    scripts/franky_sim_ns.sh python benchmarks/franka_study.py [--quick]

(--quick: at most 3 trials per run; --cpus-may-sleep: without the PM QoS request that
keeps the CPUs out of deep idle states during the 1 kHz loop). The simulator runs at 0.3-1x real time on a busy
2-core machine (robot time is what the trial is indexed by, so that changes no figure but
the wall times); the callback times are those of this machine's load, printed with it.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from ilc_pin.learn import run_config

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = {"torque": ROOT / "configs/robot/fr3_torque_circle.yaml",
           "joint_impedance": ROOT / "configs/robot/fr3_impedance_circle.yaml"}
SIM = ["plant.franka.host=127.0.0.1", "plant.franka.realtime=ignore"]
#: Law 2.b with the gains of configs/robot/panda_torque_circle.yaml's comment (half those of
#: configs/panda_joint_circle.yaml).
LAW_2B = ("learning.updates=[{law: 2, operator: b, "
          "Lp: [53.0, 155.0, 98.0, 96.0, 4.3, 5.4, 0.67], "
          "Lv: [13.3, 38.8, 24.6, 23.9, 1.1, 1.35, 0.17]}]")
LAWS = {"norm_optimal": ([], 10), "2.b": ([LAW_2B], 30)}
TOL = 1e-6


def study(config: Path, law: str, out: Path, max_iterations: int,
          extra: tuple[str, ...] = ()) -> dict:
    overrides, _ = LAWS[law]
    stamps: list[float] = []
    start = time.perf_counter()
    summary, _ = run_config(config, out, overrides=[*SIM, *overrides, *extra,
                                                    f"stop.max_iterations={max_iterations}"],
                            on_trial=lambda p: stamps.append(time.perf_counter()))
    J = [np.nan if j is None else j for j in summary["J"]]
    robot = out / "robot"
    raws = [np.load(p) for p in sorted(robot.glob("trial_????_states.npz"))]
    again = [np.load(p) for p in sorted(robot.glob("trial_????_attempt*_states.npz"))]
    N = round(2.0 / 1e-3)
    recorded = [1.0 - float(z["missed"]) / (N + 1) for z in raws + again]
    ticks = np.concatenate([z["tick"] for z in raws + again]) * 1e6
    below = [i for i, j in enumerate(J) if j < TOL]
    return {"J": J, "to_tol": below[0] if below else None, "stop": summary["stop_reason"],
            "recorded": recorded, "extra": [int(z["extra"]) for z in raws + again],
            "again": len(again), "gaps": [int(z["longest_gap"]) for z in again],
            "iteration_s": np.diff([start, *stamps]),
            "home_s": [float(z["home_wall_s"]) for z in raws],
            "trial_s": [float(z["trial_wall_s"]) for z in raws],
            "tick_us": np.percentile(ticks, [50, 99, 99.9]), "ticks": len(ticks)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="at most 3 trials per run")
    ap.add_argument("--cpus-may-sleep", action="store_true",
                    help="plant.franka.keep_cpus_awake=false (no PM QoS request)")
    args = ap.parse_args()
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())} "
          f"({os.cpu_count()} cores)")
    with tempfile.TemporaryDirectory() as tmp:
        for name, config in CONFIGS.items():
            for law, (_, limit) in LAWS.items():
                extra = ("plant.franka.keep_cpus_awake=false",) if args.cpus_may_sleep else ()
                r = study(config, law, Path(tmp) / f"{name}_{law}", 2 if args.quick else limit,
                          extra)
                print(f"\n{name}, {law}: stop {r['stop']}; trials to J < {TOL:g}: "
                      f"{r['to_tol'] if r['to_tol'] is not None else 'not reached'}")
                print("  J: " + " ".join(f"{j:.3g}" for j in r["J"]))
                print(f"  samples recorded (every attempt): min {min(r['recorded']) * 100:.2f} "
                      f"%, mean {np.mean(r['recorded']) * 100:.3f} % (extra states: "
                      f"{sum(r['extra'])}); trials played again: {r['again']} (longest "
                      f"gaps {r['gaps']} ms)")
                print(f"  wall time per trial [s]: move to q0 median "
                      f"{np.median(r['home_s']):.2f}, 2 s trial median "
                      f"{np.median(r['trial_s']):.2f}, whole iteration median "
                      f"{np.median(r['iteration_s']):.2f}")
                med, p99, p999 = r["tick_us"]
                print(f"  callback per tick over {r['ticks']} ticks [us]: median {med:.1f}, "
                      f"p99 {p99:.1f}, p99.9 {p999:.1f}")
    print(f"\nload average at end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
