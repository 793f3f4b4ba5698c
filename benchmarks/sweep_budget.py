"""What the sweep member budget bounds (docs/guide/sweeps.md, "The member budget").

    python benchmarks/sweep_budget.py

validate: load a sweep of MAX_MEMBERS (10,000) members of configs/paper/ex1b_law2b.yaml
          (a 100 x 100 grid) and validate every member's config, as `ilc-pin sweep` does
          before it starts: wall time in all and per member.
lazy:     make 10^5 members of a sweep of 10^17 (a range of 10^9 values crossed with 10^8
          random samples, the budget raised) without validating them: wall time, and the
          traced peak of the Python heap (tracemalloc) for 10^4 and 10^5 members, which
          must not grow with the member count.
check:    the re-run's check of one finished member (config hash, manifest of its files,
          row against summary.json) for a member of 51 trials, against running it.

The load average is printed with each figure: the machine may be shared.
"""

from __future__ import annotations

import itertools
import os
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from ilc_pin.sweep import parse_sweep, run_sweep  # noqa: E402
from ilc_pin.sweep.backends import InlineBackend  # noqa: E402
from ilc_pin.sweep.integrity import damage  # noqa: E402
from ilc_pin.sweep.member import read_row  # noqa: E402
from ilc_pin.sweep.spec import MAX_MEMBERS  # noqa: E402

BASE = str(REPO / "configs/paper/ex1b_law2b.yaml")


def load() -> str:
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def validate() -> None:
    side = int(MAX_MEMBERS ** 0.5)
    start = time.perf_counter()
    sweep = parse_sweep({"base": BASE, "parameters": [
        {"path": "feedback.Kp", "range": {"start": 5.0, "stop": 50.0, "num": side}},
        {"path": "stop.tolerance", "range": {"start": 1e-6, "stop": 1e-3, "num": side,
                                             "scale": "log"}}]}, REPO, "budget")
    for member in sweep.members():
        sweep.member_config(member)
    took = time.perf_counter() - start
    print(f"validate: {sweep.size} members in {took:.1f} s ({1e3 * took / sweep.size:.2f} ms "
          f"per member); {load()}")


def lazy(count: int = 10**5) -> None:
    def huge():
        return parse_sweep({"base": BASE, "max_members": 10**17, "parameters": [
            {"path": "feedback.Kp", "range": {"start": 5.0, "stop": 50.0, "num": 10**9}},
            {"name": "plant", "samples": 10**8, "random": {
                "stop.tolerance": {"loguniform": [1e-6, 1e-3]}}}]}, REPO, "lazy")

    start = time.perf_counter()
    sweep = huge()
    made = sum(1 for _ in itertools.islice(sweep.members(), count))
    took = time.perf_counter() - start
    peaks = []
    for n in (count // 10, count):  # traced separately: tracing slows everything down
        tracemalloc.start()
        sum(1 for _ in itertools.islice(huge().members(), n))
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    print(f"lazy: {made} of {sweep.size:.1e} members made in {took:.1f} s "
          f"({1e6 * took / made:.0f} us each); traced heap peak {peaks[0] / 1e6:.2f} MB for "
          f"{count // 10}, {peaks[1] / 1e6:.2f} MB for {count}; {load()}")


def check() -> None:
    sweep = parse_sweep({"base": BASE, "set": {"stop.max_iterations": 50,
                                               "stop.tolerance": 1e-12},
                         "parameters": [{"path": "feedback.Kp", "values": [10.0]}]},
                        REPO, "check")
    member = next(sweep.members())
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        run_sweep(sweep, Path(tmp) / "out", InlineBackend())
        ran = time.perf_counter() - start
        folder = Path(tmp) / "out/members" / member.name
        config = sweep.member_config(member).resolved()
        row = read_row(folder)
        repeats = 20
        start = time.perf_counter()
        for _ in range(repeats):
            assert damage(folder, row, config) is None
        checked = (time.perf_counter() - start) / repeats
        size = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
    print(f"check: one member of {row['iterations'] + 1} trials ({size / 1e6:.1f} MB) checked "
          f"in {1e3 * checked:.1f} ms; running it took {ran:.2f} s; {load()}")


if __name__ == "__main__":
    validate()
    lazy()
    check()
