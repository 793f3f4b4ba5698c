"""`ilc-pin sweep SWEEP.yaml`: run every member of a sweep in parallel (Dask or local
processes), a progress bar on a terminal, one line per member otherwise."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ilc_pin.cli.common import echo_until_closed, fmt_J

EPILOG = """examples:
  ilc-pin sweep configs/sweeps/ex2a_gain_grid.yaml                 2 local Dask workers
  ilc-pin sweep configs/sweeps/ex2a_gain_grid.yaml --workers 1 --out runs/grid
  ilc-pin sweep SWEEP.yaml --scheduler tcp://10.0.0.5:8786        an existing cluster
  ilc-pin plot runs/ex2a_gain_grid                                heatmap and J curves

A re-run into the same --out skips finished members whose folders are intact, runs
damaged and failed ones again and resumes unfinished ones.

exit codes:
  0    every member ran (converged or not)
  1    some members failed (their errors are in sweep.csv), the others ran
  2    bad input: the sweep file, --out, a folder of another sweep or with a link in
       it; nothing ran
  4    every member failed
  130  interrupted (Ctrl-C): every finished member is kept; run the command again
"""

#: `ilc-pin sweep` exit codes (2 is every command's bad-input code).
ALL_RAN, SOME_FAILED, ALL_FAILED = 0, 1, 4


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "sweep", help="run many configs from one base (grids, random samples, Monte Carlo)",
        description="Run every member of a sweep file (configs/sweeps/) in parallel: each "
        "member is a normal result folder OUT/members/mNNNN; OUT/sweep.csv has one row per "
        "member.", epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sweep", help="YAML sweep file")
    p.add_argument("--out", help="sweep folder (default: runs/<sweep name>)")
    p.add_argument("--workers", type=int, help="worker processes (default: one per core)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="use the Dask cluster at this address, e.g. tcp://HOST:8786")
    p.add_argument("--backend", choices=("auto", "dask", "processes"), default="auto",
                   help="auto (default): Dask if installed, else local processes")
    p.add_argument("--max-members", type=int, metavar="N",
                   help="run a sweep of up to N members (default: the file's max_members, "
                   "else 10000)")
    p.add_argument("--quiet", action="store_true", help="print only the final lines")
    p.set_defaults(func=cmd_sweep)


def cmd_sweep(args: argparse.Namespace) -> int:
    from ilc_pin.sweep import SweepError, load_sweep, make_backend, run_sweep
    from ilc_pin.sweep.report import load_sweep_result, report_lines
    from ilc_pin.sweep.runner import claim_folder

    if args.max_members is not None and args.max_members < 1:
        raise SweepError(f"--max-members {args.max_members}: need at least 1")
    sweep = load_sweep(args.sweep, args.max_members)
    out = Path(args.out) if args.out else Path("runs") / sweep.name
    claim_folder(sweep, out, create=False)  # a bad --out: refused before workers start
    start = time.perf_counter()
    backend = make_backend(args.backend, args.workers, args.scheduler)
    show = Display(sys.stdout.isatty(), args.quiet, sweep.short_columns)
    show.line(f"sweep {sweep.name}: {sweep.size} members on {backend.describe()}, "
              f"writing {out}")
    try:
        info = run_sweep(sweep, out, backend, on_progress=show.update)
    except KeyboardInterrupt:
        show.close()
        print("\ninterrupted: every finished member is kept; run the same command again to "
              "continue", file=sys.stderr)
        return 130
    finally:
        backend.close()
    show.close()
    for line in report_lines(load_sweep_result(out)):
        print(line)
    if info.get("redone"):
        print(f"{info['redone']} finished member(s) had a damaged folder and ran again "
              "(see the warnings above)")
    print(f"{info['done']} done ({info['converged']} converged), {info['failed']} failed "
          f"of {sweep.size} in {time.perf_counter() - start:.1f} s; table in "
          f"{out / 'sweep.csv'}")
    return exit_code(info)


def exit_code(info: dict) -> int:
    """ALL_FAILED if no member ran, SOME_FAILED if some failed, else ALL_RAN."""
    if info["failed"] and not info["done"]:
        return ALL_FAILED
    return SOME_FAILED if info["failed"] else ALL_RAN


class Display:
    """A bar redrawn in place on a terminal; otherwise (and above the bar) one line per
    finished member unless quiet."""

    def __init__(self, tty: bool, quiet: bool, columns: list[str]) -> None:
        self.tty, self.quiet, self.columns = tty, quiet, columns
        self.echo = echo_until_closed()
        self._bar = False

    def line(self, text: str) -> None:
        if not self.quiet:
            self._clear()
            self.echo(text)

    def update(self, p) -> None:  # p: SweepProgress
        if p.last is not None:
            member, row = p.last
            values = ", ".join(f"{c}={member.columns[c]}" for c in self.columns[:4])
            what = (f"{row.get('stop_reason')} after {row.get('iterations')} iterations, "
                    f"J = {fmt_J(row.get('final_J'))}" if row.get("status") == "done"
                    else f"FAILED: {row.get('error')}")
            self.line(f"{member.name} [{values}]: {what} ({row.get('wall_time', 0):.1f} s)")
        if self.tty:
            sys.stdout.write("\r" + bar(p) + "\x1b[K")
            sys.stdout.flush()
            self._bar = True

    def _clear(self) -> None:
        if self._bar:
            sys.stdout.write("\r\x1b[K")
            self._bar = False

    def close(self) -> None:
        if self._bar:
            sys.stdout.write("\n")
            self._bar = False


def bar(p, width: int = 30) -> str:
    """`[#########.....] 12/40 done, 1 failed, 2 running, ETA 1m05s`."""
    finished = p.done + p.failed
    filled = int(width * finished / max(p.total, 1))
    eta = p.eta
    shown = "--" if eta is None else (f"{int(eta // 60)}m{int(eta % 60):02d}s" if eta >= 60
                                      else f"{eta:.0f}s")
    return (f"[{'#' * filled}{'.' * (width - filled)}] {p.done}/{p.total} done, "
            f"{p.failed} failed, {p.running} running, ETA {shown}")
