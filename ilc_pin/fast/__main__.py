"""python -m ilc_pin.fast [--force]: build the compiled rollout now, say where and how long.

Exit status 1 (with the reason) if it cannot be built, so CI fails loudly.
"""

from __future__ import annotations

import argparse
import logging
import sys

from .build import BuildError, build


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m ilc_pin.fast", description=__doc__)
    parser.add_argument("--force", action="store_true", help="rebuild even if cached")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    try:
        report = build(force=args.force)
    except BuildError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if report.cached:
        print(f"fast rollout already built: {report.path}")
    else:
        print(f"fast rollout built in {report.seconds:.1f} s (compiler peak memory "
              f"{report.max_rss_mb:.0f} MB): {report.path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
