"""`ilc-pin plot` and `ilc-pin compare`: figures of result folders. matplotlib is imported
only when one of them runs, never by `ilc-pin --help` or `import ilc_pin`."""

from __future__ import annotations

import argparse
from pathlib import Path

PLOT_EPILOG = """figures (PNG, and SVG with --svg):
  J.png               J per iteration (log axis), tolerance line, stop reason
  error.png           error e1 of each output coordinate over time, selected iterations
  joints.png          joint positions and velocities: first, end of each phase, last trial
  inputs.png          feedforward and feedback input of the last trial, with its limits
  path.png            task-space runs: the path in the task plane per selected iteration
  manipulability.png  runs that record it: w(q) before and after optimising

a sweep folder (`ilc-pin sweep`): heatmap_iterations.png and heatmap_J.png over the first
two swept parameters, J_curves.png of every member, converged.png (random parameters)

examples:
  ilc-pin plot runs/ex1b_law2b                         writes runs/ex1b_law2b/plots/*.png
  ilc-pin plot runs/ex1c_step_law2b --iterations 0,1,5,10,last --svg --out figs/
"""

COMPARE_EPILOG = """examples:
  ilc-pin compare runs/ex1b_law1a runs/ex1b_law2b runs/ex1b_law2c --out figs/
  ilc-pin compare runs/reproduce/ex1b_* --title "Table 1" --name table1
"""


def cmd_plot(args: argparse.Namespace) -> int:
    from ilc_pin.plots import plot_run
    from ilc_pin.plots.series import parse_iterations
    from ilc_pin.store.results import load_run
    from ilc_pin.sweep.report import is_sweep_folder

    if is_sweep_folder(args.result):
        return plot_sweep_folder(args)
    run = load_run(args.result)
    iterations = parse_iterations(args.iterations) if args.iterations else None
    out = Path(args.out) if args.out else run.directory / "plots"
    paths = plot_run(run, out, iterations, args.svg, echo=None if args.quiet else print)
    print(f"{run.name}: {len(paths)} files in {out} ({len(run.trials)} trials, "
          f"{run.summary.get('stop_reason', 'no summary.json')})")
    return 0


def plot_sweep_folder(args: argparse.Namespace) -> int:
    """A sweep folder (`ilc-pin sweep`): heatmaps, J curves, fraction converged."""
    from ilc_pin.plots.sweep import plot_sweep
    from ilc_pin.sweep.report import load_sweep_result, report_lines

    result = load_sweep_result(args.result)
    out = Path(args.out) if args.out else result.directory / "plots"
    paths = plot_sweep(result, out, args.svg, echo=None if args.quiet else print)
    for line in report_lines(result):
        print(line)
    print(f"{result.info.get('name')}: {len(paths)} files in {out} ({len(result.rows)} "
          "members)")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from ilc_pin.plots import compare_runs
    from ilc_pin.plots.series import motion_marked, motion_note
    from ilc_pin.store.results import load_run

    runs = [load_run(d) for d in args.results]
    paths = compare_runs(runs, Path(args.out) / f"{args.name}.png", args.title, args.svg)
    print(f"wrote {', '.join(map(str, paths))} ({len(runs)} runs)")
    for run in runs:  # measured trials read at a time found by matching the motion
        note = motion_note(motion_marked(run), len(run.trials))
        if note:
            print(f"{run.name} ({run.directory}): J {note}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    raw = argparse.RawDescriptionHelpFormatter
    p = subparsers.add_parser(
        "plot", help="write the figures of one result folder (PNG, optionally SVG)",
        description="Draw the figures of a result folder written by `ilc-pin run`.\n"
        "An unfinished or interrupted run is drawn with the trials that finished.",
        epilog=PLOT_EPILOG, formatter_class=raw)
    p.add_argument("result", metavar="RESULT_DIR",
                   help="a result folder of `ilc-pin run`, or a sweep folder")
    p.add_argument("--out", metavar="DIR", help="folder for the figures "
                   "(default: RESULT_DIR/plots)")
    p.add_argument("--iterations", metavar="LIST",
                   help="comma-separated trials for error.png and path.png, e.g. 0,5,10,last "
                   "(negative numbers count from the end; default: every 5th and the last)")
    p.add_argument("--svg", action="store_true", help="also write each figure as SVG")
    p.add_argument("--quiet", action="store_true", help="print only the final line")
    p.set_defaults(func=cmd_plot)

    p = subparsers.add_parser(
        "compare", help="J per iteration of several runs on one plot",
        description="Draw J per iteration of several result folders on one log axis\n"
        "(e.g. the rows of the paper's Table 1), one legend entry per run name.",
        epilog=COMPARE_EPILOG, formatter_class=raw)
    p.add_argument("results", nargs="+", metavar="RESULT_DIR", help="result folders")
    p.add_argument("--out", metavar="DIR", default=".",
                   help="folder for the figure (default: the current folder)")
    p.add_argument("--name", default="compare_J",
                   help="file name without extension (default: %(default)s)")
    p.add_argument("--title", default="", help="figure title")
    p.add_argument("--svg", action="store_true", help="also write the figure as SVG")
    p.set_defaults(func=cmd_compare)
