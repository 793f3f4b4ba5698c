"""Fuzzing URDFs: any mutation of robots/planar_2link.urdf (attribute values, removed or
repeated elements, renamed links) either loads into a physically meaningful model or
raises `RobotError`; never another exception, never urdfdom's C++ lines on the terminal."""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ilc_pin.errors import IlcError, RobotError
from ilc_pin.model.registry import ROBOTS_DIR
from ilc_pin.model.robot import load_robot

SOURCE = (ROBOTS_DIR / "planar_2link.urdf").read_text()
EXAMPLES = int(os.environ.get("ILC_FUZZ_EXAMPLES", "150"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None,
                derandomize=not os.environ.get("ILC_FUZZ_RANDOM"),
                suppress_health_check=[HealthCheck.too_slow,
                                       HealthCheck.function_scoped_fixture])

numbers = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "-1", "0", "-0", "1e308", "1e-300", "", "abc",
                     "1 2", "0 0 0", "0 0 2", "1 0 0", "nan 0 1", "link1", "base", "ee",
                     "joint1", "fixed", "prismatic", "continuous", "floating", "weird",
                     "&amp;", "x" * 300]),
    st.floats(allow_nan=False, allow_infinity=False, width=32).map(repr),
    st.lists(st.floats(-5, 5, width=32), min_size=3, max_size=3).map(
        lambda v: " ".join(map(repr, v))))


@st.composite
def mutated_urdfs(draw: st.DrawFn) -> str:
    root = ET.fromstring(SOURCE)
    for _ in range(draw(st.integers(1, 3))):
        elements = list(root.iter())
        el = draw(st.sampled_from(elements))
        kind = draw(st.sampled_from(["attribute", "attribute", "attribute", "remove",
                                     "duplicate", "drop_attribute"]))
        if kind in ("attribute", "drop_attribute") and el.attrib:
            key = draw(st.sampled_from(sorted(el.attrib)))
            if kind == "attribute":
                el.set(key, draw(numbers))
            else:
                del el.attrib[key]
        elif kind in ("remove", "duplicate") and el is not root:
            parent = next(p for p in root.iter() if el in list(p))
            if kind == "remove":
                parent.remove(el)
            else:
                parent.append(ET.fromstring(ET.tostring(el)))
    return ET.tostring(root, encoding="unicode")


def assert_physical(robot) -> None:
    """What a model that loaded must satisfy: finite, positive-definite M(q) at a few q,
    finite n(q, v) and forward dynamics, finite non-negative damping, ordered limits whose
    ranges do not overflow, finite non-negative velocity and effort limits, and a finite
    number of RK4 sub-steps for its friction (what the plant takes)."""
    from ilc_pin.model import gains

    rng = np.random.default_rng(0)
    assert np.isfinite(robot.damping).all() and (robot.damping >= 0).all()
    limits = robot.limits
    assert (limits.q_min <= limits.q_max).all()
    finite = np.isfinite(limits.q_min) & np.isfinite(limits.q_max)
    with np.errstate(over="ignore"):
        assert np.isfinite((limits.q_max - limits.q_min)[finite]).all()
    for a in (limits.v_max, limits.tau_max):
        assert np.isfinite(a).all() and (a >= 0).all()
    for _ in range(3):
        q = robot.neutral() + rng.uniform(-1, 1, robot.nq) * (robot.nq == robot.nv)
        v = rng.uniform(-1, 1, robot.nv)
        M = robot.M(q)
        assert np.isfinite(M).all() and np.linalg.eigvalsh(M).min() > 0
        assert np.linalg.cond(M) < 1e16  # M(q) can be inverted in double precision
        assert np.isfinite(robot.n(q, v)).all()
        assert np.isfinite(robot.forward_dynamics(q, v, np.ones(robot.nv))).all()
    n, stiff = gains.substeps(robot, robot.neutral(), 0.001)
    assert np.isfinite(stiff) and n >= 1


@pytest.mark.slow
@FUZZ
@given(text=mutated_urdfs())
def test_a_mutated_urdf_loads_a_physical_model_or_raises_robot_error(tmp_path: Path, capfd,
                                                                      text: str) -> None:
    path = tmp_path / "arm.urdf"
    path.write_text(text)
    try:
        robot = load_robot(path)
    except IlcError as exc:
        assert str(exc).strip()
    else:
        assert_physical(robot)
    assert capfd.readouterr().err == ""


@settings(FUZZ, max_examples=max(EXAMPLES // 3, 10))
@given(text=mutated_urdfs(), cut=st.floats(0, 1))
def test_a_cut_or_garbled_urdf_raises_robot_error(tmp_path: Path, capfd, text: str,
                                                  cut: float) -> None:
    path = tmp_path / "arm.urdf"
    path.write_bytes(text.encode()[:int(cut * len(text))] + b"\xff<")
    with pytest.raises(RobotError) as raised:
        load_robot(path)
    assert str(raised.value).strip()
    assert capfd.readouterr().err == ""


#: Every number of the planar URDF a model uses: (element path, attribute).
NUMBERS = [("joint/origin", "xyz"), ("joint/origin", "rpy"), ("joint/limit", "lower"),
           ("joint/limit", "upper"), ("joint/limit", "velocity"), ("joint/limit", "effort"),
           ("joint/dynamics", "damping"), ("joint/dynamics", "friction"),
           ("link/inertial/origin", "xyz"), ("link/inertial/origin", "rpy"),
           ("link/inertial/mass", "value")] + [
           ("link/inertial/inertia", k) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")]
#: Finite values that are absurd for a robot, with a few plausible ones between.
ABSURD = st.sampled_from(["1e308", "-1e308", "1.7976931348623157e308", "1e200", "1e30",
                          "-1e30", "1e21", "1e12", "1e9", "1e6", "1e3", "1e-300", "-1e-300",
                          "5e-324", "0", "1", "-1", "3.0", "0.5"])


@st.composite
def urdfs_with_absurd_numbers(draw: st.DrawFn) -> str:
    root = ET.fromstring(SOURCE)
    for _ in range(draw(st.integers(1, 3))):
        where, attr = draw(st.sampled_from(NUMBERS))
        el = draw(st.sampled_from(root.findall(where)))
        n = 3 if attr in ("xyz", "rpy") else 1
        values = [draw(ABSURD) if draw(st.booleans()) or n == 1 else "0" for _ in range(n)]
        el.set(attr, " ".join(values))
    return ET.tostring(root, encoding="unicode")


@pytest.mark.slow
@FUZZ
@given(text=urdfs_with_absurd_numbers())
def test_absurd_numbers_anywhere_in_a_urdf_give_a_physical_model_or_robot_error(
        tmp_path: Path, capfd, text: str) -> None:
    path = tmp_path / "arm.urdf"
    path.write_text(text)
    try:
        robot = load_robot(path)
    except IlcError as exc:
        assert str(exc).strip()
    else:
        assert_physical(robot)
    assert capfd.readouterr().err == ""
