"""The replay page in a real browser (headless Chromium): exported pages of a primitive-shape
arm (planar_2link), a mesh arm (UR5) and a task-space run (planar_3link), and a live page
that receives trials while they are written.

The arm's drawn poses are read back from three.js and compared with Pinocchio's forward
kinematics; controls are clicked as a user would; plots are checked on their canvases.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

import numpy as np
import pinocchio as pin
import pytest
from conftest import ViewProcess

from ilc_pin import viewer
from ilc_pin.store.results import list_trials, read_trial, trial_path, write_json
from ilc_pin.viewer import browser
from ilc_pin.viewer.runs import load_finished_run
from ilc_pin.viewer.scene import fk_path, joint_reference, run_robot

pytestmark = pytest.mark.browser

RUNS = ["planar_joint", "ur5_joint", "planar3_task"]
CHANGED_LEVEL = 24  # a pixel changed if a channel moved by more than this (of 255)
CURSOR_RGB = (0xd6, 0x00, 0x8f)


@dataclass
class Shown:
    """An exported replay open in a browser page."""

    page: Any
    run: Path
    name: str


@pytest.fixture(scope="module", params=RUNS)
def shown(request: pytest.FixtureRequest, made_run: Any, open_page: Any,
          tmp_path_factory: pytest.TempPathFactory) -> Iterator[Shown]:
    run = made_run(request.param)
    out = viewer.export_html(run, tmp_path_factory.mktemp("html") / "replay.html")
    page = open_page(out.as_uri(), offline=True, size=(1200, 760))  # no network at all
    browser.wait_ready(page)
    yield Shown(page, run, request.param)


def _shot(page: Any) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB"), dtype=int)


def _changed(a: np.ndarray, b: np.ndarray) -> int:
    return int((np.abs(a - b).max(axis=2) > CHANGED_LEVEL).sum())


def _hidden_difference(page: Any, what: str) -> int:
    """Changed pixels between the scene with and without `what` (robot, ghost, ...)."""
    before = _shot(page)
    page.evaluate("(w) => ilcViewer.setVisible(w, false)", what)
    browser.next_frames(page)
    after = _shot(page)
    page.evaluate("(w) => ilcViewer.setVisible(w, true)", what)
    browser.next_frames(page)
    return _changed(before, after)


def _state(page: Any) -> dict[str, Any]:
    return page.evaluate("() => ilcViewer.state()")


# ---- the 3-D replay ----------------------------------------------------------------------

def test_the_page_requests_nothing_but_itself(shown: Shown) -> None:
    for url in shown.page.requests:
        assert url == shown.page.url or urlparse(url).scheme in ("data", "blob"), url


def test_the_arm_is_where_pinocchio_puts_it_at_every_shown_time(shown: Shown) -> None:
    run = load_finished_run(shown.run)
    robot = run_robot(run)
    geom = robot.visual_model()
    data, gdata = robot.model.createData(), geom.createData()
    drawn_names = shown.page.evaluate("() => ilcViewer.data.parts.map(p => p.name)")
    objects = [geom.getGeometryId(n) for n in drawn_names]
    stride = shown.page.evaluate("() => ilcViewer.data.stride")
    for iteration, t in [(0, 0.0), (0, 0.21), (len(run.trials) - 1, 0.37)]:
        browser.seek(shown.page, t, iteration)
        state = _state(shown.page)
        assert state["iteration"] == iteration and state["t"] == pytest.approx(t)
        k = min(state["sample"] * stride, len(run.trials[iteration].t) - 1)
        assert run.trials[iteration].t[k] <= t + 1e-6
        q = run.trials[iteration].q[k]
        pin.forwardKinematics(robot.model, data, q)
        pin.updateGeometryPlacements(robot.model, data, geom, gdata)
        poses = shown.page.evaluate("() => ilcViewer.partPoses()")
        for pose, g in zip(poses, objects):
            drawn = np.array(pose).reshape(4, 4).T  # three.js matrices are column-major
            np.testing.assert_allclose(drawn, gdata.oMg[g].homogeneous, atol=2e-5)
        marker = shown.page.evaluate("() => ilcViewer.marker()")
        frame = shown.page.evaluate("() => ilcViewer.data.frame")
        np.testing.assert_allclose(marker, fk_path(robot, q[None], frame)[0], atol=2e-5)


def test_the_ghost_arm_follows_the_reference_joints_in_joint_space_runs_only(shown: Shown) -> None:
    run = load_finished_run(shown.run)
    ghost = shown.page.evaluate("() => ilcViewer.ghostPoses()")
    if shown.name == "planar3_task":
        assert ghost is None
        return
    robot = run_robot(run)
    browser.seek(shown.page, 0.3, 0)
    k = _state(shown.page)["sample"] * shown.page.evaluate("() => ilcViewer.data.stride")
    q_ref = joint_reference(run.trials[0].r, robot)[k]
    geom = robot.visual_model()
    data, gdata = robot.model.createData(), geom.createData()
    pin.forwardKinematics(robot.model, data, q_ref)
    pin.updateGeometryPlacements(robot.model, data, geom, gdata)
    names = shown.page.evaluate("() => ilcViewer.data.parts.map(p => p.name)")
    for pose, name in zip(shown.page.evaluate("() => ilcViewer.ghostPoses()"), names):
        np.testing.assert_allclose(np.array(pose).reshape(4, 4).T,
                                   gdata.oMg[geom.getGeometryId(name)].homogeneous, atol=2e-5)
    assert _hidden_difference(shown.page, "ghost") > 500


def test_the_arm_the_reference_and_the_tool_marker_are_drawn(shown: Shown) -> None:
    browser.seek(shown.page, 0.25, 0)
    assert _hidden_difference(shown.page, "robot") > 1000
    assert _hidden_difference(shown.page, "reference") > 150
    assert _hidden_difference(shown.page, "marker") > 20


def test_the_trace_grows_with_time_and_earlier_iterations_stay_whole(shown: Shown) -> None:
    last = _state(shown.page)["trials"] - 1
    counts = []
    for t in (0.05, 0.2, 0.45):
        browser.seek(shown.page, t, last)
        counts.append(shown.page.evaluate("(i) => ilcViewer.traceDrawn(i)", last))
    assert counts[0] < counts[1] < counts[2]
    samples = shown.page.evaluate("() => ilcViewer.data.samples")
    assert shown.page.evaluate("() => ilcViewer.traceDrawn(0)") == samples  # played before
    browser.seek(shown.page, 0.2, 0)
    assert shown.page.evaluate("(i) => ilcViewer.traceDrawn(i)", last) == 0  # not yet played


# ---- the controls ------------------------------------------------------------------------

def test_play_advances_the_time_and_pause_stops_it(shown: Shown) -> None:
    page = shown.page
    browser.seek(page, 0.0, 0)
    page.click("#play")
    page.wait_for_function("() => ilcViewer.state().t > 0.02", timeout=10_000, polling=20)
    assert _state(page)["playing"]
    page.click("#play")
    t = _state(page)["t"]
    page.wait_for_timeout(200)
    assert not _state(page)["playing"] and _state(page)["t"] == t
    assert page.inner_text("#clock") == f"t = {t:.2f} / {page.evaluate('() => ilcViewer.data.T'):.2f} s"


def test_the_time_slider_sets_the_shown_time(shown: Shown) -> None:
    page = shown.page
    T = page.evaluate("() => ilcViewer.data.T")
    page.fill("#time", "600")  # an input event, as a drag would send
    assert _state(page)["t"] == pytest.approx(0.6 * T)
    assert page.inner_text("#clock").startswith(f"t = {0.6 * T:.2f}")


def test_the_speed_choice_changes_how_fast_time_runs(shown: Shown) -> None:
    """Shown time per page time [s/s] from play until 80 % of the trial, at two speeds."""
    page = shown.page
    rates = {}
    for speed in ("0.25", "1"):
        page.select_option("#speed", speed)
        browser.seek(page, 0.0, 0)
        rates[speed] = page.evaluate("""async () => {
            const start = performance.now(), end = 0.8 * ilcViewer.data.T;
            document.getElementById("play").click();
            while (ilcViewer.state().t < end) await new Promise(r => setTimeout(r, 10));
            const t = ilcViewer.state().t, elapsed = (performance.now() - start) / 1000;
            document.getElementById("play").click();
            return t / elapsed; }""")
    assert _state(shown.page)["speed"] == 1
    assert rates["0.25"] < 0.6 * rates["1"], rates


def test_next_and_the_iteration_boxes_change_the_shown_iteration(shown: Shown) -> None:
    page = shown.page
    n = _state(page)["trials"]
    page.evaluate(f"() => ilcViewer.choose([0, {n - 1}])")
    browser.seek(page, 0.1, 0)
    page.click("#next")
    assert _state(page)["iteration"] == n - 1
    assert page.inner_text("#shown").startswith(f"iteration {n - 1} (J = ")
    page.uncheck(f"#iterations input[data-i='{n - 1}']")
    assert _state(page)["chosen"] == [0] and _state(page)["iteration"] == 0
    page.check(f"#iterations input[data-i='{n - 1}']")
    assert _state(page)["chosen"] == [0, n - 1]


# ---- the plots ---------------------------------------------------------------------------

def _cursor_columns(page: Any, name: str) -> list[int]:
    """Canvas columns of plot `name` that hold the cursor colour."""
    return page.evaluate("""([name, rgb]) => {
        const u = ilcViewer.plots[name], c = u.ctx, w = c.canvas.width, h = c.canvas.height;
        const img = c.getImageData(0, 0, w, h).data, cols = new Set();
        for (let y = 0; y < h; y++) for (let x = 0; x < w; x++) {
          const i = 4 * (y * w + x);
          if (Math.abs(img[i] - rgb[0]) < 8 && Math.abs(img[i + 1] - rgb[1]) < 8 &&
              Math.abs(img[i + 2] - rgb[2]) < 8) cols.add(x);
        }
        return Array.from(cols);
    }""", [name, list(CURSOR_RGB)])


def test_the_three_plots_are_drawn_with_their_series(shown: Shown) -> None:
    page = shown.page
    n = _state(page)["trials"]
    m, nv = page.evaluate("() => [ilcViewer.data.m, ilcViewer.data.nv]")
    series = page.evaluate("() => Object.fromEntries(Object.entries(ilcViewer.plots).map("
                           "([k, u]) => [k, u.series.length]))")
    chosen = len(_state(page)["chosen"])
    assert series["J"] == 5  # x, J, tolerance, probes, shown
    assert series["E"] == 1 + chosen * m
    assert series["U"] >= 1 + nv
    J = page.evaluate("() => ilcViewer.plots.J.data[1]")
    assert len(J) == n
    ink = page.evaluate("""() => Object.fromEntries(Object.entries(ilcViewer.plots).map(([k, u]) => {
        const c = u.ctx, d = c.getImageData(0, 0, c.canvas.width, c.canvas.height).data;
        let n = 0; for (let i = 0; i < d.length; i += 4) if (d[i + 3] > 0) n++;
        return [k, n]; }))""")
    assert all(v > 2000 for v in ink.values()), ink


def test_the_J_chart_says_when_J_is_relative_to_a_start_found_from_the_motion(
        made_run: Any, open_page: Any, tmp_path: Path) -> None:
    """A run whose trial files are marked (measured trials, start found from the motion):
    the J chart's axis and series are labelled so; the same run unmarked is labelled J."""
    from dataclasses import replace

    from ilc_pin.store.results import write_trial

    mark = "J (relative to a start found from the motion)"
    source = made_run("planar_joint")
    marked = Path(shutil.copytree(source, tmp_path / "marked"))
    for path in list_trials(marked):
        write_trial(marked, replace(read_trial(path), J_relative_to="motion"))
    for run, want in ((marked, mark), (source, "J")):
        out = viewer.export_html(run, tmp_path / f"{run.name}.html")
        page = open_page(out.as_uri(), offline=True, size=(1200, 760))
        browser.wait_ready(page)
        labels = page.evaluate("() => [ilcViewer.plots.J.axes[1].label, "
                               "ilcViewer.plots.J.series[1].label]")
        assert labels == [want, want]


def test_the_error_and_command_plots_follow_the_time_cursor(shown: Shown) -> None:
    page = shown.page
    for t in (0.1, 0.4):
        browser.seek(page, t, 0)
        for name in ("E", "U"):
            u_cursor = page.evaluate("(n) => ilcViewer.plots[n].ilcCursor", name)
            assert u_cursor == pytest.approx(t)
            x = page.evaluate("([n, t]) => Math.round(ilcViewer.plots[n].valToPos(t, 'x', true))",
                              [name, t])
            cols = _cursor_columns(page, name)
            assert cols and min(abs(c - x) for c in cols) <= 2, (name, t, x, cols[:5])


def test_the_J_plot_marks_the_shown_iteration(shown: Shown) -> None:
    page = shown.page
    n = _state(page)["trials"]
    browser.seek(page, 0.0, n - 1)
    shown_series = page.evaluate("() => ilcViewer.plots.J.data[4]")
    assert [i for i, v in enumerate(shown_series) if v is not None] == [n - 1]
    assert page.evaluate("() => ilcViewer.plots.J.ilcCursor") == n - 1
    assert page.evaluate("() => ilcViewer.plots.J.scales.y.distr") == 3  # log scale


# ---- live --------------------------------------------------------------------------------

def test_a_live_page_shows_a_new_trial_within_a_second_and_says_why_the_run_stopped(
        made_run: Any, open_page: Any, tmp_path: Path) -> None:
    """Served by `ilc-pin view` in its own process, as a user runs it next to a run."""
    source = made_run("planar_joint")
    run = Path(shutil.copytree(source, tmp_path / "live"))
    for path in list_trials(run)[2:]:
        path.unlink()
    write_json(run / "summary.json", {"stop_reason": "running", "J": [
        read_trial(p).J for p in list_trials(run)]})
    view = ViewProcess(str(run), "--port", "0")
    try:
        page = open_page(view.url, size=(1200, 760))
        browser.wait_ready(page)
        assert _state(page)["trials"] == 2
        assert "running: 2 trials" in page.inner_text("#status")
        for index in (2, 3):
            staged = run / f"staged_{index}.npz"
            shutil.copy(trial_path(source, index), staged)
            landed = time.time()
            os.replace(staged, trial_path(run, index))  # lands at once, as the writer does
            page.wait_for_function(f"() => ilcViewer.shownAt({index}) !== null",
                                   timeout=5000, polling=100)
            shown_after = page.evaluate(f"() => ilcViewer.shownAt({index})") / 1000 - landed
            timing = [round(x - landed, 3) for x in
                      page.evaluate(f"() => ilcViewer.trialTiming({index})")]
            assert 0 < shown_after < 1.0, f"poll sent, answered, drawn after: {timing}"
        assert _state(page)["chosen"] == [0, 3]  # follows the latest trial
        assert page.evaluate("() => ilcViewer.plots.J.data[1].length") == 4
        write_json(run / "summary.json", {"stop_reason": "converged", "J": [
            read_trial(p).J for p in list_trials(run)]})
        page.wait_for_function("() => ilcViewer.state().status.startsWith('stopped')",
                               timeout=3000, polling=50)
        assert "stopped after 4 trials: converged (J fell below the tolerance)" in \
            page.inner_text("#status")
    finally:
        view.stop()
    assert view.proc.returncode is not None


def test_a_session_page_gives_the_safety_verdict_of_the_shown_command(
        made_run: Any, open_page: Any, tmp_path: Path) -> None:
    run = Path(shutil.copytree(made_run("planar_joint"), tmp_path / "session"))
    # as safety.Verdict.to_dict writes them: a clipped command names what it broke unclipped
    clipped = {"ok": True, "violations": [{"text": "joint1 torque 80 N m > 50 N m"}],
               "clipped": ["u_ff joint1 to 50 N m"], "scale": 1.0}
    refused = {"ok": False, "violations": [{"text": "joint2 speed 9 rad/s > 5 rad/s"}],
               "clipped": [], "scale": 1.0}
    (run / "session.json").write_text(json.dumps({"commands": [
        {"iteration": 0, "source": "zero", "safety": None},
        {"iteration": 1, "source": "update", "safety": clipped},
        {"iteration": 3, "source": "update", "safety": refused}]}))
    out = viewer.export_html(run, tmp_path / "session.html", iterations="all")
    page = open_page(out.as_uri(), offline=True, size=(1200, 760))
    browser.wait_ready(page)
    expected = {0: "command for trial 0: zero, no safety check",
                1: "command for trial 1: clipped: u_ff joint1 to 50 N m",
                2: "command for trial 2: no safety record",
                3: "command for trial 3: REFUSED: joint2 speed 9 rad/s > 5 rad/s"}
    for iteration, text in expected.items():
        browser.seek(page, 0.1, iteration)
        assert page.inner_text("#verdict") == text
    assert "(session, joint space" in page.inner_text("#title")
