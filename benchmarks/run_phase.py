"""Wall time of what `ilc-pin run` does after its imports, in a fresh process.

`benchmarks/startup.py` times whole commands; this script splits one off: a child first
lists the modules a run of configs/paper/ex1b_law2b.yaml imports, then each fresh child
imports them all and times `main(["run", ...])` alone (reading and checking the config,
loading the robot, 28 trials, every trial and summary written durably, fsyncs included).
Medians (and quartiles) of --repeats children; the load average is printed, as the
fsyncs make the figure depend on the disk and on what else runs.

    python benchmarks/run_phase.py [--repeats 15]
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "configs" / "paper" / "ex1b_law2b.yaml"
#: As in startup.py: bytecode may be read and written, like a pip-installed package's.
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def run_once(out: Path) -> None:
    from ilc_pin.cli import main

    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["run", str(CONFIG), "--quiet", "--out", str(out)]) == 0


def child(mode: str, modules: str | None) -> None:
    tmp = Path(tempfile.mkdtemp())
    try:
        if mode == "list":
            run_once(tmp / "run")
            print(json.dumps(sorted(m for m, v in sys.modules.items() if v is not None)))
            return
        for name in json.loads(Path(modules or "").read_text()):
            with contextlib.suppress(Exception):
                importlib.import_module(name)
        start = time.perf_counter()
        run_once(tmp / "run")
        print(time.perf_counter() - start)
    finally:
        shutil.rmtree(tmp)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--child", choices=("list", "time"), help=argparse.SUPPRESS)
    parser.add_argument("--modules", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child, args.modules)
        return
    py, me = sys.executable, str(Path(__file__).resolve())
    subprocess.run([py, "-m", "ilc_pin.sim.fast"], check=True, stdout=subprocess.DEVNULL, env=ENV,
                   cwd=ROOT)
    listed = subprocess.run([py, me, "--child", "list"], check=True, capture_output=True,
                            text=True, env=ENV, cwd=ROOT).stdout
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
        f.write(listed)
    try:
        load = os.getloadavg()[0]
        times = sorted(float(subprocess.run(
            [py, me, "--child", "time", "--modules", f.name], check=True,
            capture_output=True, text=True, env=ENV, cwd=ROOT).stdout)
            for _ in range(args.repeats))
    finally:
        os.unlink(f.name)
    q = statistics.quantiles(times, n=4)
    print(f"load average at start {load:.2f}, end {os.getloadavg()[0]:.2f}; "
          f"{args.repeats} fresh processes")
    print(f"run phase of ilc-pin run {CONFIG.relative_to(ROOT)} (imports done): "
          f"median {statistics.median(times) * 1e3:.1f} ms, quartiles {q[0] * 1e3:.1f} to "
          f"{q[2] * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
