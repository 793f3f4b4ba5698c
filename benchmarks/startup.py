"""Whole-command wall time of `ilc-pin run` against a plain numpy script of the same run.

Times `python -m ilc_pin run configs/paper/ex1b_law2b.yaml` (a fresh result folder each
time, every trial written durably to disk as usual) and `benchmarks/baseline_ex1b_numpy.py`
(the same experiment written without ilc_pin, no files; closed-form dynamics, and with
--pin Pinocchio's ABA), interleaved, and prints medians of wall and CPU time and the
ratios (target: <= 1.0). Then times `--help` of every subcommand (target: each
under 0.3 s). The compiled trial loop is built first if needed, so a first build's compile
time is not counted. The machine's load average is printed: on a busy machine the
figures scatter, the ratio less so.

    python benchmarks/startup.py [--repeats 11]
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "configs" / "paper" / "ex1b_law2b.yaml"
BASELINE = ROOT / "benchmarks" / "baseline_ex1b_numpy.py"


#: The children's environment: bytecode may be read and written (see the docstring).
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def compile_package(py: str) -> None:
    """Compile the bytecode of the ilc_pin the children import, as pip install would."""
    where = subprocess.run([py, "-c", "import ilc_pin; print(ilc_pin.__file__)"], check=True,
                           capture_output=True, text=True, cwd=ROOT, env=ENV).stdout.strip()
    subprocess.run([py, "-m", "compileall", "-q", str(Path(where).parent)], check=True,
                   cwd=ROOT, env=ENV)


def timed(cmd: list[str]) -> tuple[float, float]:
    """(wall, CPU) seconds of one run of cmd, CPU = user + system of the child (output
    discarded; a failure stops the benchmark)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, cwd=ROOT, env=ENV)
    elapsed = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return elapsed, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def wall(cmd: list[str]) -> float:
    return timed(cmd)[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=11)
    args = parser.parse_args()
    py = sys.executable
    from ilc_pin.cli import COMMANDS

    subprocess.run([py, "-m", "ilc_pin.sim.fast"], check=True, stdout=subprocess.DEVNULL, env=ENV)
    compile_package(py)
    tmp = Path(tempfile.mkdtemp())
    run = [py, "-m", "ilc_pin", "run", str(CONFIG), "--quiet", "--out"]
    wall(run + [str(tmp / "warm")])  # fills the URDF check's cache, like any earlier run
    load = os.getloadavg()[0]
    ours, base, base_pin = [], [], []
    for i in range(args.repeats):
        ours.append(timed(run + [str(tmp / f"run{i}")]))
        base.append(timed([py, str(BASELINE)]))
        base_pin.append(timed([py, str(BASELINE), "--pin"]))
    helps = {name: [] for name in ("", *COMMANDS)}
    for _ in range(max(3, args.repeats // 2)):
        for name in helps:
            helps[name].append(wall([py, "-m", "ilc_pin", *([name] if name else []), "--help"]))
    shutil.rmtree(tmp)
    w_ours, c_ours = (statistics.median(x) for x in zip(*ours))
    w_base, c_base = (statistics.median(x) for x in zip(*base))
    w_pin, c_pin = (statistics.median(x) for x in zip(*base_pin))
    print(f"load average at start {load:.2f}, end {os.getloadavg()[0]:.2f}; "
          f"medians of {args.repeats}, interleaved")
    print(f"{'command':50s} {'wall [s]':>9s} {'CPU [s]':>8s}")
    print(f"{'ilc-pin run configs/paper/ex1b_law2b.yaml':50s} {w_ours:9.3f} {c_ours:8.3f}")
    print(f"{'numpy script (benchmarks/baseline_ex1b_numpy.py)':50s} {w_base:9.3f} {c_base:8.3f}")
    print(f"{'  ratio (target <= 1.0)':50s} {w_ours / w_base:9.2f} {c_ours / c_base:8.2f}")
    print(f"{'numpy + pin.aba script (same, --pin)':50s} {w_pin:9.3f} {c_pin:8.3f}")
    print(f"{'  ratio':50s} {w_ours / w_pin:9.2f} {c_ours / c_pin:8.2f}")
    w_py, c_py = (statistics.median(x) for x in zip(*(timed([py, "-c", "pass"])
                                                       for _ in range(5))))
    print(f"{'bare python (-c pass)':50s} {w_py:9.3f} {c_py:8.3f}")
    for name, times in helps.items():
        label = f"ilc-pin {name + ' ' if name else ''}--help (target < 0.3)"
        print(f"{label:50s} {statistics.median(times):9.3f}")


if __name__ == "__main__":
    main()
