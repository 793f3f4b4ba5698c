"""The figures section of `ilc-pin reproduce`'s table.md: per paper example (config
`paper.example`), J of its runs on one plot, then each run's own figures."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Callable, Sequence

from ilc_pin.store.results import Run, load_run
from ilc_pin.plots.figures import compare_runs, plot_run

#: Per-run figures shown in the report (J is in the comparison already).
REPORT_FIGURES = ("error", "joints", "inputs", "path", "manipulability")


def example_of(run: Run) -> str:
    return str((run.config.get("paper") or {}).get("example") or "")


def group_by_example(runs: Sequence[Run]) -> dict[str, list[Run]]:
    """Runs by `paper.example` ("1B", "2A", ...), sorted by example; "" holds the others."""
    groups: dict[str, list[Run]] = {}
    for run in runs:
        groups.setdefault(example_of(run), []).append(run)
    return dict(sorted(groups.items(), key=lambda kv: (kv[0] == "", kv[0])))


def _link(path: Path, base: Path, alt: str) -> str:
    return f"![{alt}]({Path(os.path.relpath(path, base)).as_posix()})"


def report_section(out: Path, run_dirs: Sequence[Path],
                   echo: Callable[[str], None] | None = None, run_figures: bool = False) -> str:
    """Write one comparison per example (and, with run_figures, every run's figures);
    return markdown linking them relative to `out` (where table.md lives)."""
    runs = [load_run(d) for d in run_dirs if any((Path(d) / "trials").glob("trial_*.npz"))]
    lines, done = ["", "## Figures", ""], 0
    for example, members in group_by_example(runs).items():
        heading = f"Example {example}" if example else "Other runs"
        slug = re.sub(r"[^A-Za-z0-9_-]+", "_", example) or "other"
        compare = compare_runs(members, out / "figures" / f"compare_{slug}.png",
                               f"{heading}: tracking cost J per iteration")[0]
        lines += [f"### {heading}", "", _link(compare, out, f"J per iteration, {heading}"), ""]
        if not run_figures:
            continue
        lines += ["<details><summary>Figures of each run</summary>", ""]
        for run in members:
            done += 1
            if echo:
                echo(f"[figures {done}/{len(runs)}] {run.name}")
            written = {p.stem: p for p in plot_run(run, run.directory / "plots")}
            lines += [f"#### `{run.name}`", ""]
            lines += [_link(written[s], out, f"{run.name} {s}") for s in REPORT_FIGURES
                      if s in written]
            lines.append("")
        lines += ["</details>", ""]
    return "\n".join(lines)
