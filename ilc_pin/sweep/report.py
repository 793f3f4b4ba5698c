"""Reading a sweep folder back: its rows, and for Monte Carlo sweeps the fraction that
converged (and the trials needed) per setting of the non-random parameters."""

from __future__ import annotations

import csv
import json
import statistics
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ilc_pin.errors import ResultsError
from ilc_pin.sweep.runner import SWEEP_FILE, TABLE_FILE


@dataclass(frozen=True)
class SweepResult:
    """A sweep folder: sweep.json as `info`, sweep.csv as a list of rows (strings)."""

    directory: Path
    info: dict[str, Any]
    rows: list[dict[str, str]]

    @property
    def columns(self) -> list[str]:
        return list(self.info.get("columns", []))

    @property
    def random_columns(self) -> list[str]:
        return list(self.info.get("random_columns", []))

    @property
    def setting_columns(self) -> list[str]:
        """Swept columns that are not random draws (e.g. the learning law)."""
        return [c for c in self.columns if c not in self.random_columns]


def is_sweep_folder(path: str | Path) -> bool:
    return (Path(path) / SWEEP_FILE).is_file()


def load_sweep_result(directory: str | Path) -> SweepResult:
    directory = Path(directory)
    try:
        info = json.loads((directory / SWEEP_FILE).read_text())
        with (directory / TABLE_FILE).open(newline="") as f:
            rows = list(csv.DictReader(f))
    except (OSError, ValueError) as exc:
        raise ResultsError(f"{directory} is not a readable sweep folder ({exc}); give a "
                           "folder written by `ilc-pin sweep`") from None
    if not isinstance(info, dict):
        raise ResultsError(f"{directory / SWEEP_FILE} is not a JSON object")
    return SweepResult(directory, info, rows)


def convergence_by_setting(result: SweepResult) -> list[dict[str, Any]]:
    """Per setting of the non-random columns: members, converged fraction and the
    iterations of the converged ones (median, max)."""
    groups: dict[tuple[str, ...], list[dict[str, str]]] = {}
    for row in result.rows:
        groups.setdefault(tuple(row[c] for c in result.setting_columns), []).append(row)
    out = []
    for key, rows in groups.items():
        conv = [int(r["iterations"]) for r in rows if r["stop_reason"] == "converged"]
        out.append({"setting": dict(zip(result.setting_columns, key)), "members": len(rows),
                    "converged": len(conv), "fraction": len(conv) / len(rows),
                    "failed": sum(r["status"] == "failed" for r in rows),
                    "median_iterations": statistics.median(conv) if conv else None,
                    "max_iterations": max(conv) if conv else None,
                    "stop_reasons": _count(r["stop_reason"] or r["status"] for r in rows)})
    return out


def _count(items: Any) -> dict[str, int]:
    counts: dict[str, int] = {}
    for item in items:
        counts[item] = counts.get(item, 0) + 1
    return counts


def report_lines(result: SweepResult) -> list[str]:
    """What `ilc-pin sweep` prints at the end: one line per setting of a Monte Carlo sweep."""
    if not result.random_columns:
        return []
    lines = []
    for g in convergence_by_setting(result):
        what = ", ".join(f"{k}={v}" for k, v in g["setting"].items()) or "all"
        its = (f"trials needed: median {g['median_iterations']:g}, max {g['max_iterations']}"
               if g["converged"] else "none converged")
        others = ", ".join(f"{k} {n}" for k, n in sorted(g["stop_reasons"].items())
                           if k != "converged")
        lines.append(f"{what}: {g['converged']}/{g['members']} converged "
                     f"({100 * g['fraction']:.0f} %); {its}" + (f"; {others}" if others else ""))
    return lines
