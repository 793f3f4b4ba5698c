"""Figures of a sweep folder (`ilc-pin plot SWEEP_DIR`):

    heatmap_iterations.png  iterations to converge over two swept parameters (median over
                            the others; cells that did not converge say how they stopped)
    heatmap_J.png           final J over the same two parameters (log colour scale)
    J_curves.png            J per iteration of every member, coloured by a setting
    converged.png           sweeps with random parameters: fraction converged per setting
"""

from __future__ import annotations

import json
import math
import statistics
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ilc_pin.sweep.report import SweepResult, convergence_by_setting
from ilc_pin.plots.style import new_figure, run_style, save, styled

SHORT = {"converged": "", "max_iterations": "max", "diverged": "div", "singular": "sing",
         "no_improvement": "flat", "linearization_failed": "lin", "solver_failed": "qp",
         "": "fail"}


def plot_sweep(result: SweepResult, out: Path, svg: bool = False,
               echo: Callable[[str], None] | None = None) -> list[Path]:
    """Write the sweep's figures into out; returns the files."""
    from ilc_pin.safe_fs import folders

    folders(result.directory, out)  # SWEEP/plots as a link is refused (not written through)
    paths: list[Path] = []
    with styled():
        axes = heatmap_axes(result)
        if axes is not None:
            paths += save(draw_heatmap(result, axes, "iterations"), out / "heatmap_iterations",
                          svg)
            paths += save(draw_heatmap(result, axes, "final_J"), out / "heatmap_J", svg)
        paths += save(draw_curves(result), out / "J_curves", svg)
        if result.random_columns:
            paths += save(draw_converged(result), out / "converged", svg)
    if echo:
        for p in paths:
            echo(f"wrote {p}")
    return paths


def _distinct(result: SweepResult, column: str) -> list[str]:
    return list(dict.fromkeys(r[column] for r in result.rows))


def heatmap_axes(result: SweepResult) -> tuple[str, str] | None:
    """The first two swept (non-random) columns with more than one value, or None."""
    swept = [c for c in result.setting_columns if len(_distinct(result, c)) > 1]
    return (swept[0], swept[1]) if len(swept) >= 2 else None


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def draw_heatmap(result: SweepResult, axes: tuple[str, str], what: str) -> Any:
    y_col, x_col = axes
    ys, xs = _distinct(result, y_col), _distinct(result, x_col)
    grid = np.full((len(ys), len(xs)), np.nan)
    labels = [["" for _ in xs] for _ in ys]
    for i, y in enumerate(ys):
        for j, x in enumerate(xs):
            cell = [r for r in result.rows if r[y_col] == y and r[x_col] == x]
            grid[i, j], labels[i][j] = _cell(cell, what)
    title = {"iterations": "iterations to converge", "final_J": "final J"}[what]
    fig, ax = new_figure(1, 1, f"{result.info.get('name', '')}: {title}", size_rows=2)
    ax = ax[0, 0]
    shown = np.log10(grid) if what == "final_J" else grid
    image = ax.imshow(np.ma.masked_invalid(shown), cmap="viridis_r", aspect="auto",
                      origin="lower")
    fig.colorbar(image, ax=ax, label="log10 J" if what == "final_J" else "iterations")
    for i in range(len(ys)):
        for j in range(len(xs)):
            dark = not np.isnan(shown[i, j]) and image.norm(shown[i, j]) > 0.5
            ax.text(j, i, labels[i][j], ha="center", va="center", fontsize=8,
                    color="white" if dark else "black")
    ax.set_xticks(range(len(xs)), xs)
    ax.set_yticks(range(len(ys)), ys)
    ax.set_xlabel(x_col)
    ax.set_ylabel(y_col)
    ax.grid(False)
    return fig


def _cell(rows: list[dict[str, str]], what: str) -> tuple[float, str]:
    """(value, label) of a heatmap cell from its members (median over the others)."""
    if what == "iterations":
        conv = [_number(r["iterations"]) for r in rows if r["stop_reason"] == "converged"]
        if not conv:
            reasons = {SHORT.get(r["stop_reason"], r["stop_reason"]) for r in rows}
            return math.nan, "/".join(sorted(reasons))
        value = statistics.median(conv)
        more = f" ({len(conv)}/{len(rows)})" if len(rows) > 1 else ""
        return value, f"{value:g}{more}"
    finite = [x for x in (_number(r["final_J"]) for r in rows) if x > 0 and math.isfinite(x)]
    if not finite:
        return math.nan, "—"
    value = statistics.median(finite)
    return value, f"{value:.2g}"


def draw_curves(result: SweepResult) -> Any:
    """J per iteration of every member (log axis), one colour per value of a setting."""
    fig, ax = new_figure(1, 1, f"{result.info.get('name', '')}: J per iteration, "
                         f"{len(result.rows)} members", size_rows=2)
    ax = ax[0, 0]
    key = next((c for c in result.setting_columns if len(_distinct(result, c)) > 1), None)
    values = _distinct(result, key) if key else [""]
    seen: set[str] = set()
    for row in result.rows:
        J = _member_J(result.directory, row["member"])
        if not J:
            continue
        group = row[key] if key else ""
        style = run_style(values.index(group))
        label = f"{key} = {group}" if key and group not in seen else None
        seen.add(group)
        ax.semilogy(range(len(J)), [np.nan if j is None else j for j in J],
                    alpha=0.6 if len(result.rows) > 20 else 1.0, linewidth=0.9,
                    label=label, **style)
    ax.set_xlabel("iteration")
    ax.set_ylabel("J")
    if key:
        ax.legend(loc="upper right")
    return fig


def _member_J(directory: Path, member: str) -> list[float | None]:
    try:
        summary = json.loads((directory / "members" / member / "summary.json").read_text())
    except (OSError, ValueError):
        return []
    return list(summary.get("J") or []) if isinstance(summary, dict) else []


def draw_converged(result: SweepResult) -> Any:
    groups = convergence_by_setting(result)
    fig, ax = new_figure(1, 1, f"{result.info.get('name', '')}: fraction converged",
                         size_rows=2)
    ax = ax[0, 0]
    names = [", ".join(str(v) for v in g["setting"].values()) or "all" for g in groups]
    bars = ax.bar(range(len(groups)), [g["fraction"] for g in groups], color="tab:blue")
    for b, g in zip(bars, groups):
        its = f"\nmedian {g['median_iterations']:g} it." if g["converged"] else ""
        ax.text(b.get_x() + b.get_width() / 2, b.get_height(),
                f"{g['converged']}/{g['members']}{its}", ha="center", va="bottom", fontsize=8)
    ax.set_xticks(range(len(groups)), names)
    ax.set_ylim(0, 1.25)
    ax.set_ylabel("fraction converged")
    return fig
