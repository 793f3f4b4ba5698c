"""Why ilc_pin validates its config with its own `config/schema.py`: the import cost of
the candidates, in fresh processes, against a bare interpreter.

    python benchmarks/validator_choice.py [--repeat 15]

Prints the median wall time of `python -c "import X"` minus that of `python -c "pass"`,
interleaved so that machine load hits every candidate alike, and whether each candidate
reports every error of an invalid document or only the first.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

CANDIDATES = {
    "ilc_pin.config.schema": "import ilc_pin.config.schema",
    "msgspec": "import msgspec",
    "pydantic": "import pydantic",
}

EVERY_ERROR = {
    "ilc_pin.config.schema": """
from ilc_pin.config.schema import Section, SchemaError
class S(Section):
    a: int
    b: float
try:
    S.validate({"a": "x", "b": "y"})
except SchemaError as e:
    print(len(e.problems()))
""",
    "msgspec": """
import msgspec
class S(msgspec.Struct, forbid_unknown_fields=True):
    a: int
    b: float
try:
    msgspec.convert({"a": "x", "b": "y"}, S)
except msgspec.ValidationError as e:
    print(str(e).count("Expected"))
""",
}


def wall(code: str) -> float:
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)
    return time.perf_counter() - t


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=15)
    a = p.parse_args()
    names = [n for n, code in CANDIDATES.items()
             if subprocess.run([sys.executable, "-c", code], capture_output=True).returncode == 0]
    times: dict[str, list[float]] = {n: [] for n in ["pass", *names]}
    for _ in range(a.repeat):
        times["pass"].append(wall("pass"))
        for n in names:
            times[n].append(wall(CANDIDATES[n]))
    base = statistics.median(times["pass"])
    print(f"bare interpreter: {base * 1e3:.1f} ms (median of {a.repeat})")
    for n in names:
        extra = statistics.median(times[n]) - base
        errs = ""
        if n in EVERY_ERROR:
            out = subprocess.run([sys.executable, "-c", EVERY_ERROR[n]], capture_output=True,
                                 text=True).stdout.strip()
            errs = f"; errors reported for a document with 2: {out}"
        print(f"{n:24s} +{extra * 1e3:6.1f} ms to import{errs}")


if __name__ == "__main__":
    main()
