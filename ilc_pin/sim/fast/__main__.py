"""python -m ilc_pin.sim.fast [--force] [--require]: build the compiled trial loop (and the
norm-optimal update's loops) now.

Without a C++ compiler (or pin's headers) the build is skipped with a note and exit status
0: ilc-pin then uses its Python trial loop, which gives the same results, only slower.
--require makes a failed build exit with status 1 (CI uses it to fail loudly).
"""

from __future__ import annotations

import argparse
import logging
import sys

from ilc_pin.sim.fast import notice
from ilc_pin.sim.fast.build import LINEARIZE, BuildError, BuildReport, build


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m ilc_pin.sim.fast", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--force", action="store_true", help="rebuild even if cached")
    parser.add_argument("--require", action="store_true",
                        help="exit with status 1 if the compiled loop cannot be built")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    try:
        report = build(force=args.force)
    except BuildError as exc:
        if args.require:
            print(f"error: {exc}", file=sys.stderr)
            return 1
        print(f"skipped the compiled trial loop and the compiled norm-optimal update: {exc}\n"
              "ilc-pin works without them: it uses its Python trial loop and Python "
              "norm-optimal update (same results, about 3 to 6 times slower). To build them "
              "later, install a C++ compiler (g++) and run `python -m ilc_pin.sim.fast`.")
        notice.mark_shown()
        return 0
    say("fast rollout", report)
    try:  # the norm-optimal update's loops: a second module, built the same way
        say("fast norm-optimal update", build(force=args.force, ext=LINEARIZE))
    except BuildError as exc:
        if args.require:
            print(f"error: {exc}", file=sys.stderr)
            return 1
        print(f"skipped the compiled norm-optimal update: {exc}\n"
              "ilc-pin uses its Python path for it (same results, slower).")
    return 0


def say(what: str, report: BuildReport) -> None:
    if report.cached:
        print(f"{what} already built: {report.path}")
    else:
        print(f"{what} built in {report.seconds:.1f} s (compiler peak memory "
              f"{report.max_rss_mb:.0f} MB): {report.path}")


if __name__ == "__main__":
    sys.exit(main())
