"""The one look of every ilc_pin figure: sizes, fonts, colours, saving.

Figures are `matplotlib.figure.Figure` objects drawn on the Agg canvas directly, so plotting
never touches pyplot's global state or an interactive backend.
"""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

WIDTH = 7.5          # [in]
ROW_HEIGHT = 2.3     # [in] per row of axes
HEADER_HEIGHT = 0.8  # [in] for the title and the space below the last axis
DPI = 150

RC: dict[str, Any] = {
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "figure.titlesize": 10,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "lines.linewidth": 1.3,
    "legend.frameon": False,
    "savefig.dpi": DPI,
    "svg.fonttype": "none",
}

REFERENCE = {"color": "black", "linestyle": "--", "linewidth": 1.0}
LIMIT = {"color": "tab:red", "linestyle": "-.", "linewidth": 0.9}
TOLERANCE = {"color": "0.25", "linestyle": ":", "linewidth": 1.4}


def figure_size(rows: int) -> tuple[float, float]:
    """(width, height) [in] of a figure with `rows` rows of axes."""
    return WIDTH, HEADER_HEIGHT + ROW_HEIGHT * rows


def pixel_size(rows: int) -> tuple[int, int]:
    """(width, height) [px] of the saved PNG."""
    w, h = figure_size(rows)
    return round(w * DPI), round(h * DPI)


@contextmanager
def styled() -> Iterator[None]:
    """Apply the house rcParams while a figure is drawn and saved."""
    with matplotlib.rc_context(RC):
        yield


def new_figure(rows: int, cols: int = 1, title: str = "", sharex: bool = True,
               size_rows: int | None = None) -> tuple[Figure, np.ndarray]:
    """A figure of `rows` x `cols` axes (returned as a (rows, cols) array) with a title,
    sized for `size_rows` rows (default `rows`)."""
    fig = Figure(figsize=figure_size(size_rows or rows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, sharex=sharex, squeeze=False)
    if title:
        fig.suptitle(title)
    return fig, axes


def trial_colors(n: int) -> list[tuple[float, float, float, float]]:
    """n colours from early (light) to late (dark) trials; the last is the darkest."""
    cmap = matplotlib.colormaps["viridis_r"]
    return [cmap(x) for x in np.linspace(0.15, 1.0, n)] if n > 1 else [cmap(1.0)]


def run_style(i: int) -> dict[str, Any]:
    """Colour and line style of the i-th run in a comparison (10 colours x 3 dashes)."""
    return {"color": f"C{i % 10}", "linestyle": ("-", "--", ":")[(i // 10) % 3]}


def save(fig: Figure, path: Path, svg: bool = False) -> list[Path]:
    """Write fig to path (.png) and, if svg, next to it as .svg; returns the files. Each is
    written atomically (`results.atomic_write`): a full disk or a read-only folder is a
    `ResultsError` and leaves an earlier figure intact."""
    from ilc_pin.store.results import atomic_write

    paths = [path.with_suffix(".png")] + ([path.with_suffix(".svg")] if svg else [])
    for p in paths:
        atomic_write(p, lambda f, fmt=p.suffix[1:]: fig.savefig(f, format=fmt), p.suffix)
    return paths
