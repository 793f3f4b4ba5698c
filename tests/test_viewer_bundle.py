"""What the page receives about a result folder: trials at the page's samples as float32,
the traced frame's path by forward kinematics, limits, the stop reason, the default traced
frame, and new trial files picked up as they land."""

from __future__ import annotations

import base64
import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import edit_config

from ilc_pin.config.sections import RobotCfg
from ilc_pin.model.build import build_robot
from ilc_pin.store.results import list_trials, read_trial, trial_path, write_json, write_trial
from ilc_pin.viewer.bundle import (
    MAX_SAMPLES,
    MIN_SAMPLES,
    TRIAL_BUDGET,
    FolderFeed,
    sample_index,
    stride_for,
)
from ilc_pin.viewer.page import page
from ilc_pin.viewer.scene import end_effector_frame


def _f32(text: str, columns: int) -> np.ndarray:
    return np.frombuffer(base64.b64decode(text), "<f4").reshape(-1, columns)


def _planar_tip(q: np.ndarray) -> np.ndarray:
    a, b = q[:, 0], q[:, 0] + q[:, 1]
    return np.column_stack([np.cos(a) + np.cos(b), np.sin(a) + np.sin(b), np.zeros(len(q))])


@pytest.mark.parametrize("n, trials, columns", [(101, 4, 9), (5001, 50, 26), (20001, 1, 26),
                                                (3, 2, 4)])
def test_the_stride_keeps_the_trials_in_budget_and_the_last_sample(n, trials, columns) -> None:
    stride = stride_for(n, trials, columns)
    k = sample_index(n, stride)
    assert k[0] == 0 and k[-1] == n - 1 and np.all(np.diff(k) <= stride)
    assert len(k) <= max(MAX_SAMPLES, n) and len(k) >= min(MIN_SAMPLES, n)
    if len(k) > MIN_SAMPLES:
        assert 4 * columns * trials * (len(k) - 1) <= TRIAL_BUDGET


def test_a_trial_is_sent_at_the_page_samples_with_its_tool_path(planar: Path) -> None:
    feed = FolderFeed(planar)
    data = feed.page_data()
    trial = read_trial(trial_path(planar, 2))
    sent = data["trials"][2]
    k = sample_index(len(trial.t), data["stride"])
    t = np.frombuffer(base64.b64decode(data["t"]), "<f4")
    np.testing.assert_allclose(t, trial.t[k], atol=1e-6)
    np.testing.assert_allclose(_f32(sent["q"], 2), trial.q[k], atol=1e-6)
    np.testing.assert_allclose(_f32(sent["path"], 3), _planar_tip(trial.q[k]), atol=1e-6)
    np.testing.assert_allclose(_f32(sent["e"], 2), trial.e[k, :2], atol=1e-6)
    np.testing.assert_allclose(_f32(sent["u"], 2), trial.u[np.minimum(k, len(trial.u) - 1)],
                               atol=1e-4, rtol=1e-6)
    assert sent["J"] == pytest.approx(trial.J) and [s["index"] for s in data["trials"]] == [0, 1, 2, 3]
    ref = _f32(data["reference"]["path"], 3)
    np.testing.assert_allclose(ref, _planar_tip(trial.r[k, :2]), atol=1e-6)
    assert data["kind"] == "run" and data["output"] == "joint" and data["axes"] == ["joint1", "joint2"]


def test_a_trial_whose_J_is_relative_to_a_start_found_from_the_motion_is_sent_so(
        planar: Path) -> None:
    """The J chart's label comes from each trial's file (J_relative_to): a measured trial
    read at a time found from the motion is sent with from_motion, the others without."""
    t = read_trial(trial_path(planar, 2))
    write_trial(planar, dataclasses.replace(t, J_relative_to="motion"))
    write_trial(planar, dataclasses.replace(read_trial(trial_path(planar, 3)),
                                            J_relative_to="stamps"))
    assert [s["from_motion"] for s in FolderFeed(planar).trials()] == [False, False, True,
                                                                        False]


def test_a_diverged_trial_holds_its_last_pose_and_its_path_stops(planar: Path) -> None:
    t = read_trial(trial_path(planar, 1))
    q = t.q.copy()
    q[40:] = np.nan
    write_trial(planar, dataclasses.replace(t, q=q, J=float("nan"), diverged=True))
    sent = FolderFeed(planar).trials()[1]
    k = sample_index(len(q), FolderFeed(planar).stride)
    assert sent["diverged"] and sent["J"] is None and sent["finite"] == np.searchsorted(k, 40)
    shown = _f32(sent["q"], 2)
    np.testing.assert_array_equal(shown[k >= 40], np.tile(shown[k < 40][-1], ((k >= 40).sum(), 1)))
    assert np.isnan(_f32(sent["path"], 3)[k >= 40]).all()
    page(FolderFeed(planar).page_data())  # NaN is valid in base64 arrays, never in JSON


def test_new_trial_files_are_picked_up_as_they_land_and_the_stop_reason_read(planar: Path,
                                                                             tmp_path: Path) -> None:
    saved = tmp_path / "saved"
    saved.mkdir()
    for p in list_trials(planar)[2:]:
        shutil.move(p, saved / p.name)
    write_json(planar / "summary.json", {"stop_reason": "running", "J": []})
    feed = FolderFeed(planar)
    assert [t["index"] for t in feed.trials()] == [0, 1] and feed.trials(1) == []
    assert feed.status()["stop_reason"] == "running"
    (planar / "trials" / "trial_0002.npz").write_bytes(b"half a file")  # not yet whole
    assert feed.trials(1) == []
    shutil.copy(saved / "trial_0002.npz", planar / "trials")
    assert [t["index"] for t in feed.trials(1)] == [2]
    write_json(planar / "summary.json", {"stop_reason": "converged", "J": []})
    assert feed.status()["stop_reason"] == "converged"


def test_the_limits_are_the_saturation_when_configured_else_the_urdf_effort(planar: Path) -> None:
    urdf = FolderFeed(planar).limits()
    assert urdf["label"] == "URDF effort limit"
    edit_config(planar, saturation={"limit": [50.0, 20.0]})
    assert FolderFeed(planar).limits() == {"label": "saturation limit", "u_max": [50.0, 20.0]}


def test_a_session_folder_shows_the_safety_verdict_of_each_command(planar: Path) -> None:
    verdict = {"ok": True, "violations": [], "clipped": ["u_ff at joint1"], "scale": 0.5}
    (planar / "session.json").write_text(json.dumps({"commands": [
        {"iteration": 0, "source": "zero", "safety": None},
        {"iteration": 1, "source": "update", "safety": verdict}]}))
    feed = FolderFeed(planar)
    assert feed.kind() == "session"
    assert feed.status()["safety"] == {"0": {"source": "zero", "safety": None},
                                       "1": {"source": "update", "safety": verdict}}


def test_the_traced_frame_is_the_registrys_tool_centre_point() -> None:
    panda = build_robot(RobotCfg.validate({"source": "panda"}))
    assert end_effector_frame(panda) == "panda_hand_tcp"
    assert end_effector_frame(build_robot(RobotCfg.validate({"source": "ur5"}))) == "tool0"


def test_the_camera_sees_the_arm_and_the_paths_from_the_side(made_run) -> None:
    data = FolderFeed(made_run("ur5_joint")).head()
    offset = np.subtract(data["camera"]["position"], data["camera"]["target"])
    direction = offset / np.linalg.norm(offset)
    assert abs(direction[2]) < 0.75  # from the side, not from above
    ref = _f32(data["reference"]["path"], 3)
    assert np.linalg.norm(offset) > np.ptp(ref, axis=0).max()  # backed off enough to see it


def test_a_probe_trial_of_model_free_ilc_is_marked_as_a_probe(tmp_path) -> None:
    """The J chart marks a trial whose record says purpose: probe (`Trial.purpose`)."""
    import yaml

    from ilc_pin.config.sections import parse_config
    from ilc_pin.experiment import build_experiment

    data = yaml.safe_load((Path(__file__).parent / "data" / "planar_joint.yaml").read_text())
    data["learning"] = {"updates": [{"law": "model_free_gradient"}]}
    data["stop"] = {"tolerance": 1e-12, "max_iterations": 1}
    cfg = parse_config(data)
    build_experiment(cfg).loop.run(tmp_path / "run", cfg.resolved())
    assert [t["probe"] for t in FolderFeed(tmp_path / "run").trials()] == [False, True, False]
