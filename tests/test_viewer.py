"""What a replay shows, without a browser: which trials, which paths, which poses, where the
camera looks from, and the errors for bad result folders and iteration lists."""

from __future__ import annotations

import dataclasses
import logging
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import edit_config

from ilc_pin.errors import ResultsError, RobotError
from ilc_pin.store.results import list_trials, read_trial, trial_path, write_json, write_trial
from ilc_pin.viewer import load_replay, parse_iterations
from ilc_pin.viewer.geometry import frame_points, view_direction

REPO = Path(__file__).resolve().parent.parent


def _planar_tip(q: np.ndarray) -> np.ndarray:
    """Closed-form tip of the planar 2-link arm (l1 = l2 = 1 m), shape (K, 3)."""
    a, b = q[:, 0], q[:, 0] + q[:, 1]
    return np.column_stack([np.cos(a) + np.cos(b), np.sin(a) + np.sin(b), np.zeros(len(q))])


# ---- what is shown -----------------------------------------------------------------------

def test_import_ilc_pin_and_its_viewer_does_not_import_meshcat() -> None:
    code = ("import sys, ilc_pin, ilc_pin.viewer, ilc_pin.cli; ilc_pin.cli.build_parser(); "
            "print(sorted(m for m in ('meshcat', 'playwright', 'zmq', 'trimesh', "
            "'fast_simplification') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=REPO, check=True).stdout
    assert out.strip() == "[]"


def test_a_joint_space_replay_traces_the_tip_and_its_reference_by_forward_kinematics(
        planar: Path) -> None:
    replay = load_replay(planar, "0,last")
    trials = [read_trial(p) for p in list_trials(planar)]
    assert replay.indices == [0, 3] and replay.frame == "ee" and replay.output_type == "joint"
    for seg, trial in zip(replay.segments, (trials[0], trials[3])):
        np.testing.assert_allclose(seg.path, _planar_tip(trial.q), atol=1e-12)
    np.testing.assert_allclose(replay.q_ref, trials[3].r[:, :2])
    np.testing.assert_allclose(replay.reference_path, _planar_tip(trials[3].r[:, :2]), atol=1e-12)


def test_a_task_space_replay_draws_the_reference_on_its_axes_and_has_no_ghost(
        planar: Path) -> None:
    edit_config(planar, output={"type": "task", "frame": "ee", "axes": ["x"],
                                 "jacobian": "full"})
    x_ref = np.linspace(1.2, 1.5, 101)
    for path in list_trials(planar):  # task runs store r = [x; x_dot] of the frame
        t = read_trial(path)
        r = np.column_stack([x_ref, np.gradient(x_ref)])
        write_trial(planar, dataclasses.replace(t, r=r, y=r, e=0 * r))
    replay = load_replay(planar)
    start = _planar_tip(read_trial(list_trials(planar)[0]).q[:1])[0]
    assert replay.q_ref is None and replay.output_type == "task"
    np.testing.assert_allclose(replay.reference_path[:, 0], x_ref)
    np.testing.assert_allclose(replay.reference_path[:, 1:], np.tile(start[1:], (101, 1)),
                               atol=1e-12)


def test_a_real_task_space_run_draws_its_reference_in_the_plane_of_the_task(made_run) -> None:
    run = made_run("planar3_task")
    replay = load_replay(run, "all")
    r = read_trial(list_trials(run)[-1]).r
    assert replay.output_type == "task" and replay.q_ref is None and replay.frame == "ee"
    np.testing.assert_allclose(replay.reference_path[:, :2], r[:, :2])
    np.testing.assert_allclose(replay.reference_path[:, 2], 0.0, atol=1e-12)  # start's z
    np.testing.assert_allclose(replay.segments[0].path[0], replay.reference_path[0], atol=1e-9)


def test_a_diverged_trial_holds_its_last_finite_pose_and_its_trace_stops_there(
        planar: Path) -> None:
    t = read_trial(trial_path(planar, 1))
    q = t.q.copy()
    q[40:] = np.nan
    write_trial(planar, dataclasses.replace(t, q=q, J=float("nan"), diverged=True))
    seg = load_replay(planar, "1").segments[0]
    assert seg.diverged and len(seg.path) == 40
    np.testing.assert_array_equal(seg.q[40:], np.tile(q[39], (len(q) - 40, 1)))


def test_the_camera_sees_every_point_and_looks_down_on_a_planar_motion() -> None:
    rng = np.random.default_rng(0)
    points = rng.uniform(-1, 1, (50, 3)) * [2.0, 1.0, 0.0] + [3.0, 0.0, 0.0]
    direction = view_direction(points, base=np.zeros(3))
    assert direction[2] > 0.8
    view = frame_points(points, direction, fov_deg=75.0, aspect=1.0)
    camera = view.target + view.offset
    to_points = points - camera
    along = to_points @ -direction
    angle = np.degrees(np.arccos(along / np.linalg.norm(to_points, axis=1)))
    assert np.all(along > 0) and angle.max() < 37.5  # all inside the (square) view cone


def test_a_vertical_path_is_seen_from_the_side_away_from_the_base() -> None:
    s = np.linspace(0, np.pi, 30)
    points = np.column_stack([np.ones(30), 0.2 * np.cos(s), 0.5 + 0.2 * np.sin(s)])
    assert view_direction(points, base=np.zeros(3))[0] > 0.8  # from +x: the arm is behind
    assert view_direction(points, base=np.array([2.0, 0, 0]))[0] < -0.8
    assert view_direction(points, base=np.zeros(3))[2] > 0.2  # and a little from above


# ---- choosing iterations -----------------------------------------------------------------

def test_iterations_are_numbers_and_words_in_the_given_order_without_repeats() -> None:
    J = np.array([3.0, 1.0, np.nan, 2.0])
    assert parse_iterations("0,2,last", 4, J) == [0, 2, 3]
    assert parse_iterations(None, 4, J) == [0, 3]
    assert parse_iterations("last, best, 0, last", 4, J) == [3, 1, 0]
    assert parse_iterations(["all"], 4, J) == [0, 1, 2, 3]
    assert parse_iterations("first,last", 1, J[:1]) == [0]


@pytest.mark.parametrize("spec", ["40", "-1", "0,4", "lats", ""])
def test_an_iteration_out_of_range_lists_the_valid_ones(spec: str) -> None:
    with pytest.raises(ResultsError, match=r"valid iterations are 0 to 3, or first, last, best"):
        parse_iterations(spec, 4)


# ---- bad result folders ------------------------------------------------------------------

def test_a_missing_result_folder_is_named(tmp_path: Path) -> None:
    with pytest.raises(ResultsError, match=f"{tmp_path / 'nope'} does not exist"):
        load_replay(tmp_path / "nope")


def test_a_folder_without_config_is_not_a_result_folder(tmp_path: Path) -> None:
    with pytest.raises(ResultsError, match="no config.yaml"):
        load_replay(tmp_path)


def test_a_run_stopped_before_its_first_trial_has_nothing_to_replay(planar: Path) -> None:
    shutil.rmtree(planar / "trials")
    with pytest.raises(ResultsError, match="no finished trial to replay"):
        load_replay(planar)


def test_an_interrupted_run_replays_the_trials_that_finished(planar: Path) -> None:
    trial_path(planar, 3).unlink()
    write_json(planar / "summary.json", {"stop_reason": "running", "iterations": 2})
    replay = load_replay(planar, "last")
    assert replay.indices == [2]
    with pytest.raises(ResultsError, match="0 to 2"):
        load_replay(planar, "3")


def test_an_unreadable_trial_file_ends_the_replay_before_it(planar: Path, caplog) -> None:
    trial_path(planar, 2).write_bytes(b"not a zip file")
    with caplog.at_level(logging.WARNING):
        replay = load_replay(planar, "all")
    assert replay.indices == [0, 1]
    assert "trial_0002.npz" in caplog.text


def test_a_run_whose_urdf_is_gone_names_the_path_and_how_to_fix_it(planar: Path,
                                                                   tmp_path: Path) -> None:
    urdf = tmp_path / "moved" / "my_arm.urdf"
    urdf.parent.mkdir()
    shutil.copy(REPO / "robots" / "planar_2link.urdf", urdf)
    config = yaml.safe_load((planar / "config.yaml").read_text())
    edit_config(planar, robot={**config["robot"], "source": str(urdf)})
    assert load_replay(planar).robot.name == "my_arm"
    urdf.unlink()
    with pytest.raises(RobotError) as err:
        load_replay(planar)
    assert str(urdf) in str(err.value) and "config.yaml" in str(err.value)


def test_an_unknown_traced_frame_lists_the_frames(planar: Path) -> None:
    with pytest.raises(RobotError, match="frame 'tip' not in robot .* frames: .*ee"):
        load_replay(planar, frame="tip")
