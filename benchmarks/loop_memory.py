"""Memory of a learning run against the number of iterations, and the per-trial estimate.

Runs the paper's 2-link arm (Example 1B, law 1 with operator a) with a long trial
(default N = 32000: T = 160 s at dt = 5 ms) for a fixed number of iterations and prints the
process's resident memory (RSS) after each trial, the growth from trial 1 to the last, the
peak, and what `ilc_pin.store.budget` estimated before the run. Memory must not grow with the
number of iterations: the loop keeps only the last trial (the rest is on disk).

    python benchmarks/loop_memory.py [--N 32000] [--iterations 20] [--config PATH]
"""

from __future__ import annotations

import argparse
import resource
import tempfile
from pathlib import Path

import yaml

from ilc_pin import build_experiment, parse_config
from ilc_pin.store.budget import estimate_for

ROOT = Path(__file__).resolve().parent.parent


def rss_mib() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, default=32000, help="samples per trial")
    ap.add_argument("--iterations", type=int, default=20, help="learning updates")
    ap.add_argument("--config", default=str(ROOT / "configs/paper/ex1b_law1a.yaml"))
    args = ap.parse_args()

    data = yaml.safe_load(Path(args.config).read_text())
    dt = data["time"]["dt"]
    data["time"] = {"dt": dt, "T": args.N * dt}
    data["stop"] = {**data.get("stop", {}), "tolerance": 1e-300,
                    "max_iterations": args.iterations}
    cfg = parse_config(data, Path(args.config).resolve().parent)
    before = rss_mib()
    experiment = build_experiment(cfg)
    est = estimate_for(cfg, experiment.robot)
    rss: list[float] = []
    with tempfile.TemporaryDirectory() as out:
        summary = experiment.loop.run(Path(out), cfg.resolved(),
                                      on_trial=lambda p: rss.append(rss_mib()))
        size = (Path(out) / "trials" / "trial_0000.npz").stat().st_size
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"{cfg.name}: N = {cfg.time.N}, {args.iterations} iterations, "
          f"RSS before building {before:.0f} MiB; stopped: {summary['stop_reason']}")
    for i, r in enumerate(rss):
        print(f"  after trial {i:3d}: RSS {r:7.1f} MiB")
    print(f"growth from trial 1 to trial {len(rss) - 1}: {rss[-1] - rss[1]:+.1f} MiB; "
          f"peak RSS {peak:.0f} MiB")
    print(f"estimate before the run: {est.memory_mb:.0f} MB of memory and "
          f"{est.disk_mb:.2f} MB of disk per trial; trial file written: {size / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
