"""Figures of result folders (matplotlib, Agg canvas; imported only when plotting).

    from ilc_pin import load_run
    from ilc_pin.plots import plot_run, compare_runs
    plot_run(load_run("runs/ex1b_law2b"), Path("runs/ex1b_law2b/plots"))

`series` prepares each figure's data as plain arrays (no matplotlib); `figures` draws them
in the one look of `style`.
"""

from ilc_pin.plots.figures import compare_runs, figures_for, plot_run

__all__ = ["compare_runs", "figures_for", "plot_run"]
