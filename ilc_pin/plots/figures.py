"""Thin drawing functions: a series from `series.py` in, a matplotlib `Figure` out.

    plot_run(run, out)        J.png, error.png, joints.png, inputs.png (+ path.png and
                              manipulability.png for task-space runs)
    compare_runs(runs, path)  J per iteration of several runs on one axis
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from ilc_pin.store.results import Run
from ilc_pin.trial import MOTION_MARK
from ilc_pin.plots import series as S
from ilc_pin.plots.style import (LIMIT, REFERENCE, TOLERANCE, new_figure, run_style, save, styled,
                                 trial_colors)

#: Heights (in rows of axes) of the task-path figure (equal x and y scales) and of the
#: comparison (its legend grows with the number of runs).
PATH_ROWS = 2
COMPARE_ROWS = 2
#: The y label of every figure of J (a note follows when J is relative to a start found
#: from the motion, `series.motion_note`).
J_LABEL = "J = (1/T) ∫ ||e1||² dt"


def _iteration_axis(ax: Axes) -> None:
    ax.set_xlabel("iteration (trial index)")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))


def _draw_cost_line(ax: Axes, s: S.CostSeries, label: str, **style: object) -> None:
    learn = slice(None) if s.probe is None else ~s.probe  # probes: marks, not the line
    (line,) = ax.semilogy(s.iteration[learn], s.J[learn], marker="o", markersize=2.5,
                          label=label or None, **style)
    if s.probe is not None:
        ax.semilogy(s.iteration[s.probe], s.J[s.probe], "o", markersize=4, fillstyle="none",
                    color=line.get_color(), label="probe trials" if label == "J" else None)
    bad = s.iteration[s.diverged]
    if len(bad):  # J is not finite there: mark the trial at the top edge of the axes
        ax.plot(bad, np.ones(len(bad)), "x", color=line.get_color(), markersize=8,
                markeredgewidth=2, transform=ax.get_xaxis_transform(), clip_on=False)


def draw_cost(s: S.CostSeries) -> Figure:
    fig, axes = new_figure(1, title=f"{s.name}: tracking cost J per iteration")
    ax = axes[0, 0]
    if len(s.phases) > 1:
        for i, (name, a, b) in enumerate(s.phases):
            ax.axvspan(a - 0.5, b + 0.5, color=f"C{i % 10}", alpha=0.08, linewidth=0)
            ax.text((a + b) / 2, 0.98, name, transform=ax.get_xaxis_transform(),
                    ha="center", va="top", fontsize=8, color="0.3")
    _draw_cost_line(ax, s, f"J ({s.motion})" if s.motion else "J", color="C0")
    if s.tolerance is not None:
        ax.axhline(s.tolerance, label=f"tolerance {s.tolerance:.3g}", **TOLERANCE)
    if s.diverged.any():
        ax.plot([], [], "x", color="C0", markeredgewidth=2, label="diverged (J not finite)")
    ax.set_title(s.status, loc="left")
    ax.set_ylabel(J_LABEL + (f"\n({s.motion})" if s.motion else ""))
    _iteration_axis(ax)
    _legend_below(fig, ax)
    return fig


def _legend_right(fig: Figure, ax: Axes, title: str = "") -> None:
    fig.legend(*ax.get_legend_handles_labels(), loc="outside right upper", title=title)


def _legend_below(fig: Figure, ax: Axes, title: str = "") -> None:
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 9),
               title=title, columnspacing=1.2, handlelength=1.8)


def _keep_scale(ax: Axes, trusted: Sequence[np.ndarray]) -> None:
    """y limits from the trusted curves only: a diverged trial runs off the axes instead of
    flattening every other curve to a line."""
    data = np.concatenate([np.ravel(x) for x in trusted]) if trusted else np.array([])
    data = data[np.isfinite(data)]
    if len(data):
        lo, hi = float(data.min()), float(data.max())
        pad = 0.08 * (hi - lo) if hi > lo else max(abs(hi), 1e-9)
        ax.set_ylim(lo - pad, hi + pad)


def draw_errors(s: S.ErrorSeries, name: str) -> Figure:
    m = s.e1.shape[2]
    fig, axes = new_figure(m, title=f"{name}: position error e1 = r1 - y1 after "
                           f"{', '.join(map(str, s.iterations))} iterations")
    colors = trial_colors(len(s.iterations))
    for j, ax in enumerate(axes[:, 0]):
        for e, k, c, bad in zip(s.e1, s.iterations, colors, s.diverged):
            ax.plot(s.t, e[:, j], color=c, label=f"{k}" + (" (diverged)" if bad else ""))
        ax.axhline(0.0, color="0.5", linewidth=0.6)
        if any(s.diverged) and not all(s.diverged):
            _keep_scale(ax, [e[:, j] for e, bad in zip(s.e1, s.diverged) if not bad])
        ax.set_ylabel(f"e1, {s.labels[j]} [{s.unit}]")
    axes[-1, 0].set_xlabel("t [s]")
    _legend_below(fig, axes[0, 0], "iteration")
    return fig


def draw_joints(s: S.JointSeries, name: str) -> Figure:
    n = s.q.shape[2]
    fig, axes = new_figure(n, 2, title=f"{name}: joint trajectories"
                           + (" against the reference" if s.r is not None else ""))
    colors = trial_colors(len(s.labels))
    for j in range(n):
        for col, (x, unit, what) in enumerate(((s.q, "rad", "q"), (s.v, "rad/s", "q̇"))):
            ax = axes[j, col]
            trusted = [] if s.r is None else [s.r[:, j + col * n]]
            if s.r is not None:
                ax.plot(s.t, s.r[:, j + col * n], label="reference", **REFERENCE)
            for xk, label, c, bad in zip(x, s.labels, colors, s.diverged):
                ax.plot(s.t, xk[:, j], color=c, label=label)
                trusted += [] if bad else [xk[:, j]]
            if any(s.diverged):
                _keep_scale(ax, trusted)
            ax.set_ylabel(f"{what}{j + 1} [{unit}]")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    _legend_below(fig, axes[0, 0])
    return fig


def draw_path(s: S.PathSeries, name: str) -> Figure:
    fig, axes = new_figure(1, title=f"{name}: path in the task plane", size_rows=PATH_ROWS)
    ax = axes[0, 0]
    ax.plot(s.ref[:, 0], s.ref[:, 1], label="reference", zorder=3, **REFERENCE)
    for p, k, c in zip(s.p, s.iterations, trial_colors(len(s.iterations))):
        ax.plot(p[:, 0], p[:, 1], color=c, label=f"{k}")
    ax.plot(*s.ref[0], "o", color="black", markersize=5, label="start", zorder=4)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(s.labels[0])
    ax.set_ylabel(s.labels[1])
    _legend_right(fig, ax, "iteration")
    return fig


def draw_manipulability(s: S.ManipulabilitySeries, name: str) -> Figure:
    fig, axes = new_figure(1, title=f"{name}: manipulability w = sqrt(det(J Jᵀ))")
    ax = axes[0, 0]
    for w, label, integral, style in zip(s.w, s.labels, s.integral, ("--", "-")):
        mean = integral / (s.t[-1] - s.t[0])  # the paper's measure (reading 8)
        ax.plot(s.t, w, linestyle=style,
                label=f"{label}: (1/T)∫w dt = {mean:.3g} {s.unit} (∫w dt = {integral:.3g} {s.unit} s)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"w [{s.unit}]")
    _legend_below(fig, ax)
    return fig


def _draw_limit(ax: Axes, limit: float, source: str, unit: str, data_max: float) -> None:
    """±limit as lines when near the data; else a note, so the data keep their scale."""
    text = f"{source} ±{limit:.4g} {unit}"
    if limit <= 2.0 * data_max:
        for sign in (1, -1):
            ax.axhline(sign * limit, label=text if sign > 0 else None, **LIMIT)
    else:
        ax.set_title(f"{text} (off scale)", loc="right", fontsize=7, color=LIMIT["color"])


def draw_inputs(s: S.InputSeries, name: str) -> Figure:
    nv = s.u.shape[1]
    what = "joint acceleration input" if s.unit == "rad/s²" else "torque"
    feedback = bool(np.any(np.nan_to_num(s.u_fb)))
    fig, axes = new_figure(nv, title=f"{name}: feedforward " + ("and feedback " if feedback
                           else "") + f"{what}, trial {s.index}" + ("" if feedback else
                                                                    " (no feedback)"))
    for j, ax in enumerate(axes[:, 0]):
        hold = {"baseline": None, "linewidth": 1.3}  # zero-order hold over [t_k, t_k+1)
        ax.stairs(s.u_ff[:, j], s.t, label="feedforward u_ff", color="C0", **hold)
        if feedback:
            ax.stairs(s.u_fb[:, j], s.t, label="feedback u_fb", color="C1", **hold)
        if s.saturated:
            ax.stairs(s.u[:, j], s.t, label="applied u (saturated)", color="black",
                      linestyle="--", **{**hold, "linewidth": 0.9})
        if s.limit is not None:
            data = np.abs(np.concatenate((s.u_ff[:, j], s.u_fb[:, j], s.u[:, j])))
            _draw_limit(ax, float(s.limit[j]), s.limit_source, s.unit,
                        float(np.nanmax(data)))
        ax.set_ylabel(f"u{j + 1} [{s.unit}]")
    axes[-1, 0].set_xlabel("t [s]")
    _legend_below(fig, axes[0, 0])
    return fig


def figures_for(run: Run, iterations: Sequence[int | str] | None = None
                ) -> dict[str, Callable[[], Figure]]:
    """The figures of one run by file stem, each a function drawing it."""
    S.require_trials(run)
    figs: dict[str, Callable[[], Figure]] = {
        "J": lambda: draw_cost(S.cost_series(run)),
        "error": lambda: draw_errors(S.error_series(run, iterations), run.name),
        "joints": lambda: draw_joints(S.joint_series(run), run.name),
        "inputs": lambda: draw_inputs(S.input_series(run), run.name),
    }
    if S.is_task_space(run) and run.trials[0].m >= 2:
        figs["path"] = lambda: draw_path(S.path_series(run, iterations), run.name)
    if S.has_manipulability(run):
        figs["manipulability"] = lambda: draw_manipulability(S.manipulability_series(run),
                                                             run.name)
    return figs


def plot_run(run: Run, out: Path, iterations: Sequence[int | str] | None = None,
             svg: bool = False, echo: Callable[[str], None] | None = None) -> list[Path]:
    """Write every figure of `run` into `out`; returns the files written."""
    S.select_iterations(run, iterations)  # a bad --iterations fails before any drawing
    from ilc_pin.safe_fs import folders

    folders(run.directory, out)  # RUN/plots as a link is refused (not written through)
    written = []
    for stem, draw in figures_for(run, iterations).items():
        with styled():
            paths = save(draw(), Path(out) / f"{stem}.png", svg)
        written += paths
        if echo:
            echo(f"wrote {', '.join(map(str, paths))}")
    return written


def draw_compare(runs: Sequence[S.CostSeries], title: str) -> Figure:
    fig, axes = new_figure(1, title=title, size_rows=COMPARE_ROWS)
    ax = axes[0, 0]
    for i, s in enumerate(runs):
        label = f"{s.name}: {s.stop_reason}, {len(s.J) - 1} it." + (
            f" (J {s.motion})" if s.motion else "")
        if len(s.J) == 1 and np.isfinite(s.J[0]):  # e.g. feedback only: a baseline
            ax.axhline(s.J[0], label=label, linewidth=1.0, **run_style(i))
        _draw_cost_line(ax, s, "" if len(s.J) == 1 else label, **run_style(i))
    for tol in sorted({s.tolerance for s in runs if s.tolerance is not None}):
        ax.axhline(tol, label=f"tolerance {tol:.3g}", **TOLERANCE)
    if any(s.diverged.any() for s in runs):
        ax.plot([], [], "x", color="0.3", markeredgewidth=2, label="diverged (J not finite)")
    marked = any(s.motion for s in runs)
    ax.set_ylabel(J_LABEL + (f"\n(marked runs: {MOTION_MARK})" if marked else ""))
    _iteration_axis(ax)
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=2 if len(labels) > 3 else 1)
    return fig


def compare_runs(runs: Sequence[Run], path: Path, title: str = "", svg: bool = False
                 ) -> list[Path]:
    """J per iteration of several runs on one log axis, one legend entry per run name."""
    series = [S.cost_series(r) for r in runs]
    names = [s.name for s in series]
    series = [S.CostSeries(**{**vars(s), "name": f"{s.name} ({r.directory.name})"})
              if names.count(s.name) > 1 else s for s, r in zip(series, runs)]
    with styled():
        return save(draw_compare(series, title or "tracking cost J per iteration"), Path(path),
                    svg)
