"""`ilc-pin reproduce`: run the paper's configs and write table.md (see `reproduce.py`)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ilc_pin.errors import IlcError

PAPER_CONFIGS = Path(__file__).resolve().parents[2] / "configs" / "paper"


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("reproduce", help="run the paper's configs and write table.md",
                              description="Run every config in configs/paper/ and write "
                              "OUT/table.md comparing our J and iterations with the paper's.")
    p.add_argument("--out", default="runs/reproduce", help="output folder (default: %(default)s)")
    p.add_argument("--configs", default=str(PAPER_CONFIGS),
                   help="folder of configs to run (default: the paper's)")
    p.add_argument("--run-figures", action="store_true",
                   help="also write every run's own figures into the report (slower)")
    p.add_argument("--workers", type=int,
                   help="runs in parallel, as `ilc-pin sweep` (default: one per core)")
    p.add_argument("--backend", choices=("auto", "dask", "processes", "inline"), default="auto",
                   help="auto: Dask if installed, else local processes; inline: one after "
                   "another in this process")
    p.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask cluster")
    p.add_argument("--quiet", action="store_true", help="print only the final line")
    p.set_defaults(func=cmd_reproduce)


def cmd_reproduce(args: argparse.Namespace) -> int:
    from ilc_pin.reproduce import reproduce

    folder = Path(args.configs)
    configs = sorted(folder.glob("*.yaml")) + sorted(folder.glob("*/*.yaml"))
    if not configs:
        raise IlcError(f"no *.yaml configs in {args.configs}")
    from ilc_pin.sweep.backends import InlineBackend, make_backend

    start = time.perf_counter()
    backend = (InlineBackend() if args.backend == "inline"
               else make_backend(args.backend, args.workers, args.scheduler))
    try:
        table = reproduce(configs, Path(args.out), echo=None if args.quiet else print,
                          run_figures=args.run_figures, backend=backend)
    finally:
        backend.close()
    print(f"wrote {table} ({len(configs)} runs, {time.perf_counter() - start:.1f} s)")
    return 0
