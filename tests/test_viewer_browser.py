"""The replay in a real browser (headless Chromium), live from the meshcat server and from
the exported HTML page, for a primitive-shape arm (planar_2link) and a mesh arm (UR5) in
joint space, and a task-space run (planar_3link).

Each page is loaded once per (robot, way of showing) and the checks below run on it; they
compare screenshots with a part of the scene hidden and shown, and read node poses back
from three.js to compare with Pinocchio's forward kinematics.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from typing import Any, Iterator
from urllib.parse import urlparse

import numpy as np
import pinocchio as pin
import pytest

from conftest import free_port, process_running

from ilc_pin import viewer
from ilc_pin.viewer import browser
from ilc_pin.viewer.draw import ROBOT, ReplayScene, message_count

pytestmark = pytest.mark.browser

CASES = [("planar_joint", "live"), ("planar_joint", "html"), ("ur5_joint", "live"),
         ("ur5_joint", "html"), ("planar3_task", "html")]
CHANGED_LEVEL = 24  # a pixel changed if a channel moved by more than this (of 255)


@dataclass
class Shown:
    """A replay open in a browser page."""

    page: Any
    scene: ReplayScene
    kind: str


@pytest.fixture(scope="module", params=CASES, ids=[f"{r}-{k}" for r, k in CASES])
def shown(request: pytest.FixtureRequest, made_run: Any, open_page: Any,
          tmp_path_factory: pytest.TempPathFactory) -> Iterator[Shown]:
    run_name, kind = request.param
    run = made_run(run_name)
    if kind == "html":
        out = viewer.export_html(run, tmp_path_factory.mktemp("html") / "replay.html")
        page = open_page(out.as_uri(), offline=True)  # must work with no network at all
        browser.wait_static(page)
        yield Shown(page, viewer.replay_scene(run), kind)
        return
    live = viewer.show(run, port=free_port())
    try:
        page = open_page(live.url)
        browser.wait_live(page, message_count(live.scene.commands))
        yield Shown(page, live.scene, kind)
    finally:
        pid = live.pid
        live.close()
    assert pid is not None and not process_running(pid), "the meshcat server outlived close()"


def _shot(page: Any) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB"), dtype=int)


def _changed(a: np.ndarray, b: np.ndarray) -> int:
    return int((np.abs(a - b).max(axis=2) > CHANGED_LEVEL).sum())


def _hidden_difference(page: Any, path: str) -> int:
    """Changed pixels between the scene with and without the node at `path`."""
    shown = _shot(page)
    browser.set_visible(page, path, False)
    hidden = _shot(page)
    browser.set_visible(page, path, True)
    return _changed(shown, hidden)


def _mid_time(scene: ReplayScene, segment: int, fraction: float) -> float:
    """An animation time on a frame, `fraction` of the way through segment `segment`."""
    tl = scene.timeline
    t = tl.time_of(segment, fraction * scene.replay.segments[segment].T)
    return round(t * tl.fps) / tl.fps


def test_the_robot_is_drawn(shown: Shown) -> None:
    browser.seek(shown.page, _mid_time(shown.scene, 0, 0.5))
    assert _hidden_difference(shown.page, shown.scene.robot_path) > 1000


def test_the_reference_and_every_traced_path_are_drawn(shown: Shown) -> None:
    browser.seek(shown.page, 0.0)
    assert _hidden_difference(shown.page, shown.scene.reference_path) > 150
    for path in shown.scene.trace_paths:
        assert _hidden_difference(shown.page, path) > 30, path  # a trial may barely move


def test_the_ghost_arm_is_drawn_for_a_joint_space_run_only(shown: Shown) -> None:
    if shown.scene.replay.output_type == "task":
        assert shown.scene.ghost_path is None
        return
    assert shown.scene.ghost_path is not None
    browser.seek(shown.page, _mid_time(shown.scene, 0, 0.5))
    assert _hidden_difference(shown.page, shown.scene.ghost_path) > 500


def test_two_animation_times_show_different_poses(shown: Shown) -> None:
    times = [_mid_time(shown.scene, 0, 0.1), _mid_time(shown.scene, -1, 0.7)]
    shots = []
    for t in times:
        browser.seek(shown.page, t)
        shots.append(_shot(shown.page))
    assert _changed(*shots) > 1000


def test_the_arm_is_where_forward_kinematics_puts_it(shown: Shown) -> None:
    """At a frame time the browser's node poses equal Pinocchio's at that frame's q."""
    scene, tl = shown.scene, shown.scene.timeline
    robot = scene.replay.robot
    geom = robot.visual_model()
    data, gdata = robot.model.createData(), geom.createData()
    for frame in (3, tl.n_frames // 2, tl.n_frames - 1):
        browser.seek(shown.page, frame / tl.fps)
        q = scene.replay.segments[tl.segment[frame]].q[tl.sample[frame]]
        pin.forwardKinematics(robot.model, data, q)
        pin.updateGeometryPlacements(robot.model, data, geom, gdata)
        for obj, placement in zip(geom.geometryObjects, gdata.oMg):
            parts = ["meshcat", *f"{ROBOT}/visuals/{obj.name}".split("/")]
            got = shown.page.evaluate("(p) => viewer.scene_tree.find(p).object.position"
                                      ".toArray()", parts)
            np.testing.assert_allclose(got, placement.translation, atol=1e-4)


def test_the_animation_controls_are_there(shown: Shown) -> None:
    duration = shown.page.evaluate("() => viewer.animator.duration")
    assert duration == pytest.approx(shown.scene.timeline.duration, abs=1e-6)
    names = shown.page.evaluate("() => Array.from(document.querySelectorAll('.dg "
                                ".property-name')).map(e => e.textContent)")
    assert {"play", "pause", "time"} <= set(names)


def test_the_page_loads_nothing_from_outside_the_machine(shown: Shown) -> None:
    page = shown.page
    assert page.requests, "no request was recorded at all"
    for url in page.requests:
        parsed = urlparse(url)
        local = parsed.hostname in ("127.0.0.1", "localhost") and parsed.scheme in (
            "http", "ws")
        inline = parsed.scheme in ("data", "blob")
        itself = shown.kind == "html" and url == page.url
        assert local or inline or itself, f"the page requested {url}"
