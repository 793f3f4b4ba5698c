"""Figures of result folders: every figure is a real, non-blank image of the expected size,
its data are the run's data, unfinished runs plot, and the CLI commands work."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
import yaml

from ilc_pin.cli import main
from ilc_pin.learn import run_config
from ilc_pin.errors import IlcError, ResultsError
from ilc_pin.store.results import Run, load_run, write_config, write_json, write_trial
from ilc_pin.trial import Trial, tracking_cost

REPO = Path(__file__).resolve().parent.parent
PAPER = REPO / "configs" / "paper"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


# ---- fixtures: a real joint-space run and a synthetic task-space run -------------------

@pytest.fixture(scope="module")
def joint_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Example 1B, law 2.b: a real run of the paper's config (27 iterations, ~0.2 s)."""
    out = tmp_path_factory.mktemp("runs") / "ex1b_law2b"
    run_config(PAPER / "ex1b_law2b.yaml", out)
    return out


def planar_fk(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Planar arm with unit links: end position p (2,) [m] and Jacobian J (2, n)."""
    angles = np.cumsum(q)
    c, s = np.cos(angles), np.sin(angles)
    p = np.array([c.sum(), s.sum()])
    J = np.array([[-s[i:].sum() for i in range(len(q))], [c[i:].sum() for i in range(len(q))]])
    return p, J


def manipulability(q: np.ndarray) -> float:
    _, J = planar_fk(q)
    return float(np.sqrt(np.linalg.det(J @ J.T)))


def ik_path(q0: np.ndarray, r1: np.ndarray, dt: float, alpha: float) -> np.ndarray:
    """Resolved-rate joint path along r1 (N+1, 2), null-space ascent of w with gain alpha."""
    q = [q0]
    for k in range(len(r1) - 1):
        p, J = planar_fk(q[-1])
        J_pinv = np.linalg.pinv(J)
        grad = np.array([(manipulability(q[-1] + 1e-6 * d) - manipulability(q[-1])) / 1e-6
                         for d in np.eye(len(q0))])
        dq = J_pinv @ (r1[k + 1] - p) + alpha * dt * (np.eye(len(q0)) - J_pinv @ J) @ grad
        q.append(q[-1] + dq)
    return np.array(q)


def write_task_run(directory: Path, stop_reason: str | None = "converged") -> Path:
    """A planar 3-link, task-space run as the paper's Example 2B: 4 tracking trials, 3 of
    optimising the manipulability, 2 of tracking again; kinematic plant, u in rad/s^2."""
    dt, T, N = 0.02, 1.0, 50
    t = np.arange(N + 1) * dt
    q0 = np.array([np.pi / 3, -2 * np.pi / 3, 2 * np.pi / 3])
    c0 = planar_fk(q0)[0]
    w = 2 * np.pi
    r1 = c0 + 0.25 * np.stack([1 - np.cos(w * t), np.sin(w * t)], axis=1)
    r = np.hstack([r1, 0.25 * w * np.stack([np.sin(w * t), np.cos(w * t)], axis=1)])
    phases = ["tracking"] * 4 + ["optimise"] * 3 + ["retrack"] * 2
    bump = np.sin(np.pi * t / T)[:, None] * np.array([0.2, -0.1, 0.05])
    for i, phase in enumerate(phases):
        alpha = 0.0 if i < 4 else 5.0 * min(i - 3, 3) / 3
        q = ik_path(q0, r1, dt, alpha) + 0.5 ** i * bump
        v = np.gradient(q, dt, axis=0)
        p = np.array([planar_fk(qk)[0] for qk in q])
        y = np.hstack([p, np.gradient(p, dt, axis=0)])
        u_ff = np.diff(v, axis=0) / dt + 10.0 * v[:-1]
        u_fb = -10.0 * v[:-1] * 0.1 ** i
        extra = {"manipulability": np.array([manipulability(qk) for qk in q])}
        write_trial(directory, Trial(i, t, q, v, u_ff, u_fb, u_ff + u_fb, y, r, r - y,
                                     tracking_cost(t, r - y), extra=extra, phase=phase))
    write_config(directory, {
        "name": "ex2b_synthetic",
        "robot": {"source": "planar_3link", "gravity": [0.0, 0.0, 0.0]},
        "plant": {"type": "kinematic", "damping": 10.0},
        "time": {"dt": dt, "T": T},
        "reference": {"type": "circle", "amplitude": 0.25, "omega": w, "axes": [0, 1]},
        "output": {"type": "task", "frame": "ee", "axes": ["x", "y"]},
        "saturation": None,
        "learning": {"phases": [{"name": "tracking"}, {"name": "optimise", "iterations": 3},
                                {"name": "retrack"}]},
        "stop": {"tolerance": 1e-4, "max_iterations": 50},
        "paper": {"example": "2B", "row": "Law 2, Op. b + manipulability"},
    })
    if stop_reason is not None:
        run = load_run(directory)
        write_json(directory / "summary.json", {
            "iterations": len(phases) - 1, "J": [tr.J for tr in run.trials],
            "stop_reason": stop_reason, "converged": stop_reason == "converged",
            "phases": phases, "manipulability_before": 1.0, "manipulability_after": 1.2})
    return directory


@pytest.fixture(scope="module")
def task_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_task_run(tmp_path_factory.mktemp("runs") / "ex2b_synthetic")


# ---- images --------------------------------------------------------------------------

def assert_good_png(path: Path, rows: int) -> None:
    """A PNG of the house size for `rows` rows of axes, with real content (not blank)."""
    import matplotlib.image

    from ilc_pin.plots.style import pixel_size

    assert path.read_bytes()[:8] == PNG_SIGNATURE, path
    pixels = matplotlib.image.imread(path)
    assert (pixels.shape[1], pixels.shape[0]) == pixel_size(rows), path
    assert pixels[..., :3].var() > 1e-3, f"{path} is blank"
    assert (pixels[..., :3] < 0.5).mean() > 0.005, f"{path} has almost no ink"


def test_every_figure_of_a_joint_space_run_is_a_non_blank_image_of_the_expected_size(
        joint_dir: Path, tmp_path: Path) -> None:
    from ilc_pin.plots import plot_run

    written = plot_run(load_run(joint_dir), tmp_path)
    rows = {"J": 1, "error": 2, "joints": 2, "inputs": 2}  # two joints
    assert sorted(p.stem for p in written) == sorted(rows)
    for p in written:
        assert_good_png(p, rows[p.stem])


def test_every_figure_of_a_task_space_run_is_a_non_blank_image_of_the_expected_size(
        task_dir: Path, tmp_path: Path) -> None:
    from ilc_pin.plots import plot_run

    written = plot_run(load_run(task_dir), tmp_path, svg=True)
    rows = {"J": 1, "error": 2, "joints": 3, "inputs": 3, "path": 2, "manipulability": 1}
    assert sorted({p.stem for p in written}) == sorted(rows)
    for p in written:
        if p.suffix == ".png":
            assert_good_png(p, rows[p.stem])
        else:
            assert ElementTree.parse(p).getroot().tag.endswith("svg")


# ---- the data behind the figures -----------------------------------------------------

def test_the_cost_series_is_J_of_every_trial_with_the_tolerance_and_stop_reason(
        joint_dir: Path) -> None:
    from ilc_pin.plots.series import cost_series

    run = load_run(joint_dir)
    s = cost_series(run)
    np.testing.assert_array_equal(s.J, [t.J for t in run.trials])
    np.testing.assert_array_equal(s.J, run.summary["J"])
    np.testing.assert_array_equal(s.iteration, np.arange(len(run.trials)))
    assert s.tolerance == run.config["stop"]["tolerance"]
    assert s.stop_reason == "converged" and s.status.startswith("converged after 27")


def test_J_of_a_session_written_before_trial_files_held_the_mark_is_marked_from_its_summary(
        joint_dir: Path, tmp_path: Path) -> None:
    """Trial files without J_relative_to (written before it existed): the marks come from
    summary.json's J_relative_to; a trial file's own mark comes first; only the marked
    trials are named, and a run without marks says nothing."""
    import json
    from dataclasses import replace

    import matplotlib

    matplotlib.use("Agg")
    from ilc_pin.plots.figures import draw_cost
    from ilc_pin.plots.series import cost_series

    assert cost_series(load_run(joint_dir)).motion == ""
    old = tmp_path / "old"
    shutil.copytree(joint_dir, old)
    summary = json.loads((old / "summary.json").read_text())
    K = len(summary["J"])
    write_json(old / "summary.json", summary | {"J_relative_to": ["motion", "stamps"]
                                                + ["stamps"] * (K - 2)})
    run = load_run(old)
    write_trial(old, replace(run.trials[2], J_relative_to="motion"))
    s = cost_series(load_run(old))
    mark = "relative to a start found from the motion"
    assert s.motion == f"{mark} in trials 0, 2"
    assert draw_cost(s).axes[0].get_ylabel().endswith(f"({mark} in trials 0, 2)")


def test_the_error_series_is_the_position_error_of_the_chosen_trials(joint_dir: Path) -> None:
    from ilc_pin.plots.series import error_series

    run = load_run(joint_dir)
    s = error_series(run)
    assert s.iterations == [0, 5, 10, 15, 20, 25, 27]  # the paper's Figure 3, plus the last
    for e1, k in zip(s.e1, s.iterations):
        np.testing.assert_array_equal(e1, run.trials[k].r[:, :2] - run.trials[k].y[:, :2])
    assert s.unit == "rad" and s.labels == ["joint 1", "joint 2"]
    assert error_series(run, [0, 1, 5, 10, "last"]).iterations == [0, 1, 5, 10, 27]


def test_the_joint_series_is_the_first_and_last_trial_against_the_joint_reference(
        joint_dir: Path) -> None:
    from ilc_pin.plots.series import joint_series

    run = load_run(joint_dir)
    s = joint_series(run)
    np.testing.assert_array_equal(s.q, [run.trials[0].q, run.trials[-1].q])
    np.testing.assert_array_equal(s.v, [run.trials[0].v, run.trials[-1].v])
    np.testing.assert_array_equal(s.r, run.trials[0].r)


def test_the_input_series_is_the_last_trial_with_the_urdf_effort_limits(joint_dir: Path) -> None:
    from ilc_pin.plots.series import input_series

    run = load_run(joint_dir)
    s = input_series(run)
    last = run.trials[-1]
    assert s.index == len(run.trials) - 1 and s.unit == "N m" and not s.saturated
    for name in ("u_ff", "u_fb", "u"):
        np.testing.assert_array_equal(getattr(s, name), getattr(last, name))
    np.testing.assert_array_equal(s.limit, [1000.0, 1000.0])  # robots/planar_2link.urdf
    assert s.limit_source == "URDF effort limit"


def test_task_space_series_are_the_path_in_the_plane_and_the_manipulability(
        task_dir: Path) -> None:
    from ilc_pin.plots.series import input_series, joint_series, manipulability_series, path_series

    run = load_run(task_dir)
    path = path_series(run, [0, "last"])
    np.testing.assert_array_equal(path.p, [run.trials[0].y[:, :2], run.trials[-1].y[:, :2]])
    np.testing.assert_array_equal(path.ref, run.trials[0].r[:, :2])
    assert path.labels == ("p_x [m]", "p_y [m]")
    w = manipulability_series(run)  # before: end of the first phase; after: the last trial
    np.testing.assert_array_equal(w.w, [run.trials[3].extra["manipulability"],
                                        run.trials[-1].extra["manipulability"]])
    t = run.trials[0].t
    trapezoid = [sum((wk[k] + wk[k + 1]) / 2 * (t[k + 1] - t[k]) for k in range(len(t) - 1))
                 for wk in w.w]
    np.testing.assert_allclose(w.integral, trapezoid, rtol=1e-12)
    assert w.integral[1] > w.integral[0]
    joints = joint_series(run)
    assert joints.r is None and [lab.split(" (")[0] for lab in joints.labels] == [
        "first", "end of tracking", "end of optimise", "last"]
    u = input_series(run)
    assert u.unit == "rad/s²" and u.limit is None  # URDF efforts are not accelerations


def test_saturation_limits_come_from_the_config_and_an_unloadable_robot_is_skipped(
        joint_dir: Path, caplog: pytest.LogCaptureFixture) -> None:
    from ilc_pin.plots.series import input_limit

    run = load_run(joint_dir)

    def with_config(**changes: object) -> Run:
        return Run(run.directory, {**run.config, **changes}, run.summary, run.trials)

    np.testing.assert_array_equal(input_limit(with_config(saturation={"limit": 200.0}), 2)[0],
                                  [200.0, 200.0])
    np.testing.assert_array_equal(
        input_limit(with_config(saturation={"limit": [1.0, 2.0]}), 2)[0], [1.0, 2.0])
    assert input_limit(with_config(saturation={"limit": "urdf"}), 2)[1] == \
        "saturation (URDF effort)"
    gone = with_config(robot={**run.config["robot"], "source": "/nonexistent/arm.urdf"})
    assert input_limit(gone, 2) == (None, "")
    assert "robot not loaded" in caplog.text


def test_default_iterations_are_every_fifth_and_the_last_with_at_most_eight_curves() -> None:
    from ilc_pin.plots.series import default_iterations

    assert default_iterations(0) == [0]
    assert default_iterations(3) == [0, 1, 2, 3]
    assert default_iterations(10) == [0, 2, 4, 6, 8, 10]
    assert default_iterations(27) == [0, 5, 10, 15, 20, 25, 27]
    for last in range(200):
        its = default_iterations(last)
        assert its[0] == 0 and its[-1] == last and its == sorted(set(its)) and len(its) <= 8


def test_iterations_outside_the_run_are_an_error_naming_the_available_trials(
        joint_dir: Path) -> None:
    from ilc_pin.plots.series import parse_iterations, select_iterations

    run = load_run(joint_dir)
    assert select_iterations(run, parse_iterations("0, -1, 3")) == [0, 3, 27]
    with pytest.raises(IlcError, match=r"trials 0\.\.27"):
        select_iterations(run, [40])
    with pytest.raises(IlcError, match="not an integer"):
        parse_iterations("0,five")


# ---- unfinished runs -----------------------------------------------------------------

@pytest.mark.parametrize("state", ["running", "interrupted", "no summary"])
def test_an_unfinished_run_plots_the_trials_that_finished(
        joint_dir: Path, tmp_path: Path, state: str) -> None:
    from ilc_pin.plots import plot_run
    from ilc_pin.plots.series import cost_series

    d = tmp_path / "run"
    shutil.copytree(joint_dir, d)
    for p in sorted((d / "trials").glob("*.npz"))[12:]:
        p.unlink()
    if state == "no summary":
        (d / "summary.json").unlink()
    else:
        summary = yaml.safe_load((d / "summary.json").read_text())
        write_json(d / "summary.json", {**summary, "stop_reason": state})
    run = load_run(d)
    assert len(cost_series(run).J) == 12 and "12 finished trials" in cost_series(run).status
    assert len(plot_run(run, tmp_path / "plots")) == 4


def test_a_task_run_without_summary_still_plots(tmp_path: Path) -> None:
    from ilc_pin.plots import plot_run

    run = load_run(write_task_run(tmp_path / "run", stop_reason=None))
    assert len(plot_run(run, tmp_path / "plots")) == 6


def test_a_run_without_trials_is_a_results_error(tmp_path: Path) -> None:
    from ilc_pin.plots import plot_run

    write_config(tmp_path, {"name": "empty"})
    with pytest.raises(ResultsError, match="no finished trials"):
        plot_run(load_run(tmp_path), tmp_path / "plots")


# ---- comparison and report -----------------------------------------------------------

def test_compare_draws_every_run_with_its_name_and_disambiguates_equal_names(
        joint_dir: Path, task_dir: Path, tmp_path: Path) -> None:
    from ilc_pin.plots import compare_runs

    twin = tmp_path / "twin"
    shutil.copytree(joint_dir, twin)
    runs = [load_run(joint_dir), load_run(twin), load_run(task_dir)]
    (png,) = compare_runs(runs, tmp_path / "cmp.png")
    from ilc_pin.plots.figures import COMPARE_ROWS

    assert_good_png(png, COMPARE_ROWS)


def test_reproduce_appends_one_comparison_per_paper_example_with_working_links(
        tmp_path: Path) -> None:
    from ilc_pin.reproduce import reproduce

    configs = tmp_path / "configs"
    configs.mkdir()
    for name in ("ex1b_law2b", "ex1b_feedback_only", "ex1c_step_law2b"):
        shutil.copy(PAPER / f"{name}.yaml", configs)
    lines: list[str] = []
    table = reproduce(sorted(configs.glob("*.yaml")), tmp_path / "out", echo=lines.append,
                      run_figures=True)
    text = table.read_text()
    assert "### Example 1B" in text and "### Example 1C" in text
    links = [line.split("](")[1].rstrip(")") for line in text.splitlines()
             if line.startswith("![")]
    assert "figures/compare_1B.png" in links and "figures/compare_1C.png" in links
    for link in links:
        assert (table.parent / link).is_file(), link
    assert "[figures 3/3] ex1c_step_law2b" in lines


# ---- command line --------------------------------------------------------------------

def test_import_ilc_pin_and_building_the_cli_do_not_import_matplotlib() -> None:
    code = ("import sys, ilc_pin, ilc_pin.cli; ilc_pin.cli.build_parser(); "
            "print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=REPO, env={"PYTHONPATH": str(REPO)})
    assert out.stdout.strip() == "False"


def test_cli_plot_writes_the_figures(joint_dir: Path, tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plot", str(joint_dir), "--out", str(tmp_path), "--svg",
                 "--iterations", "0,1,5,10,last"]) == 0
    for stem in ("J", "error", "joints", "inputs"):
        assert (tmp_path / f"{stem}.png").is_file() and (tmp_path / f"{stem}.svg").is_file()
    assert "8 files" in capsys.readouterr().out


def test_cli_plot_defaults_to_a_plots_folder_inside_the_run(task_dir: Path) -> None:
    assert main(["plot", str(task_dir), "--quiet"]) == 0
    assert (task_dir / "plots" / "manipulability.png").is_file()


def test_cli_compare_writes_one_figure(joint_dir: Path, task_dir: Path, tmp_path: Path) -> None:
    assert main(["compare", str(joint_dir), str(task_dir), "--out", str(tmp_path),
                 "--name", "both", "--title", "two runs"]) == 0
    assert (tmp_path / "both.png").is_file()


@pytest.mark.parametrize("command", ["plot", "compare"])
def test_a_missing_result_folder_exits_2_with_a_one_paragraph_error(
        command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([command, str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "does not exist" in err
    assert "\n\n" not in err and "Traceback" not in err


def test_bad_iterations_on_the_cli_exit_2(joint_dir: Path, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plot", str(joint_dir), "--out", str(tmp_path), "--iterations", "99"]) == 2
    assert "trials 0..27" in capsys.readouterr().err


def test_a_real_task_space_run_gets_every_figure_from_its_own_data(tmp_path: Path) -> None:
    """Example 2B as run by the engine (not synthetic): figures and their series."""
    from ilc_pin.plots import plot_run
    from ilc_pin.plots.series import manipulability_series, path_series

    out = tmp_path / "ex2b"
    summary, _ = run_config(PAPER / "ex2b_manipulability.yaml", out)
    run = load_run(out)
    written = plot_run(run, tmp_path / "plots")
    rows = {"J": 1, "error": 2, "joints": 3, "inputs": 3, "path": 2, "manipulability": 1}
    assert sorted(p.stem for p in written) == sorted(rows)
    for p in written:
        assert_good_png(p, rows[p.stem])
    path = path_series(run, [0, "last"])
    np.testing.assert_array_equal(path.p[1], run.trials[-1].y[:, :2])
    w = manipulability_series(run)
    mean = w.integral / (run.trials[0].t[-1] - run.trials[0].t[0])
    np.testing.assert_allclose(mean, [summary["manipulability_before"],
                                      summary["manipulability_after"]], rtol=1e-12)


def test_probe_trials_are_marked_apart_and_not_counted_as_iterations(tmp_path) -> None:
    """A model-free run: the J line joins the learning trials, its probe trials are marks of
    their own, and the status counts the iterations and the probes apart."""
    from ilc_pin.config.sections import parse_config
    from ilc_pin.experiment import build_experiment
    from ilc_pin.plots import series

    data = yaml.safe_load((Path(__file__).parent / "data" / "planar_joint.yaml").read_text())
    data["learning"] = {"updates": [{"law": "model_free_gradient"}]}
    data["stop"] = {"tolerance": 1e-12, "max_iterations": 2}
    cfg = parse_config(data)
    build_experiment(cfg).loop.run(tmp_path / "run", cfg.resolved())
    s = series.cost_series(load_run(tmp_path / "run"))
    assert s.probe is not None and s.probe.tolist() == [False, True, False, True, False]
    assert "after 2 iterations (and 2 probe trials)" in s.status
    assert main(["plot", str(tmp_path / "run"), "--out", str(tmp_path / "plots")]) == 0
    assert (tmp_path / "plots" / "J.png").is_file()
