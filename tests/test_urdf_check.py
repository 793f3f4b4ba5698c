"""URDF tree and physics checks: a model the user did not mean never runs silently, and the
error names the link or joint."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ilc_pin.errors import RobotError
from ilc_pin.model.registry import ROBOTS_DIR
from ilc_pin.model.robot import load_robot, resolve_urdf
from ilc_pin.model.urdf_check import check_urdf_file

PLANAR = (ROBOTS_DIR / "planar_2link.urdf").read_text()
INERTIA = ('<inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.16666666666666666" iyz="0" '
           'izz="0.16666666666666666"/>')


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "arm.urdf"
    path.write_text(text)
    return path


def error_of(tmp_path: Path, text: str) -> str:
    with pytest.raises(RobotError) as info:
        load_robot(write(tmp_path, text))
    return str(info.value)


def second(old: str, new: str) -> str:
    """PLANAR with the second occurrence of `old` (link2 / joint2) replaced."""
    i = PLANAR.index(old, PLANAR.index(old) + 1)
    return PLANAR[:i] + new + PLANAR[i + len(old):]


@pytest.mark.parametrize("mass", ["nan", "inf", "-2", "0"])
def test_a_moving_link_without_a_valid_positive_mass_is_named(tmp_path, mass) -> None:
    msg = error_of(tmp_path, second('<mass value="2"/>', f'<mass value="{mass}"/>'))
    assert "link 'link2'" in msg and "mass" in msg


def test_a_moving_link_without_an_inertial_is_named(tmp_path) -> None:
    start = PLANAR.index("<inertial>", PLANAR.index('<link name="link2">'))
    end = PLANAR.index("</inertial>", start) + len("</inertial>")
    msg = error_of(tmp_path, PLANAR[:start] + PLANAR[end:])
    assert "link 'link2' moves with joint 'joint2' but has no mass" in msg


@pytest.mark.parametrize("inertia, says", [
    ('<inertia ixx="-0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>', "positive definite"),
    ('<inertia ixx="0" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>', "positive definite"),
    ('<inertia ixx="0.1" ixy="0.5" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>', "positive definite"),
    ('<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="1"/>', "triangle inequality"),
    ('<inertia ixx="nan" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>', "finite"),
])
def test_an_unphysical_inertia_of_a_moving_link_is_named(tmp_path, inertia, says) -> None:
    msg = error_of(tmp_path, second(INERTIA, inertia))
    assert "link 'link2' <inertia>" in msg and says in msg


def test_a_zero_joint_axis_is_named(tmp_path) -> None:
    msg = error_of(tmp_path, second('<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>'))
    assert "joint 'joint2' has a zero axis" in msg


def test_a_non_unit_axis_is_normalised(tmp_path) -> None:
    scaled = load_robot(write(tmp_path, second('<axis xyz="0 0 1"/>', '<axis xyz="0 0 3"/>')))
    unit = load_robot("planar_2link")
    q = np.array([0.3, -0.7])
    assert np.allclose(scaled.M(q), unit.M(q), atol=1e-12)


def test_a_lower_limit_above_the_upper_is_named(tmp_path) -> None:
    old = 'lower="-6.283185307179586" upper="6.283185307179586"'
    msg = error_of(tmp_path, second(old, 'lower="1" upper="-1"'))
    assert "joint 'joint2': lower limit 1 is above upper limit -1" in msg


def test_negative_damping_is_named(tmp_path) -> None:
    msg = error_of(tmp_path, second('damping="1.0"', 'damping="-1.0"'))
    assert "joint 'joint2'" in msg and "damping" in msg


def test_xml_entities_are_refused(tmp_path) -> None:
    text = PLANAR.replace('<?xml version="1.0"?>',
                          '<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY m "2">]>')
    text = text.replace('<mass value="2"/>', '<mass value="&m;"/>')
    assert "entities" in error_of(tmp_path, text)


def test_a_joint_naming_a_missing_link_is_named_and_urdfdom_says_nothing(tmp_path, capfd) -> None:
    msg = error_of(tmp_path, PLANAR.replace('<child link="link2"/>', '<child link="link9"/>'))
    assert "joint 'joint2' names child link 'link9', which is not defined" in msg
    assert capfd.readouterr().err == ""


def test_two_roots_are_named(tmp_path) -> None:
    text = PLANAR.replace("</robot>", '<link name="stray"/>\n</robot>')
    assert "2 root links (base, stray)" in error_of(tmp_path, text)


def test_a_loop_is_named(tmp_path) -> None:
    loop = ('<joint name="back" type="fixed"><parent link="ee"/><child link="base"/>'
            '</joint>\n</robot>')
    msg = error_of(tmp_path, PLANAR.replace("</robot>", loop))
    assert "joints form a loop through links base" in msg


def test_a_link_with_two_parents_is_named(tmp_path) -> None:
    extra = ('<joint name="again" type="fixed"><parent link="base"/><child link="link2"/>'
             '</joint>\n</robot>')
    msg = error_of(tmp_path, PLANAR.replace("</robot>", extra))
    assert "link 'link2' is the child of joints 'joint2' and 'again'" in msg


@pytest.mark.parametrize("kind", ["link", "joint"])
def test_duplicate_names_are_named(tmp_path, kind) -> None:
    if kind == "link":
        text = PLANAR.replace("</robot>", '<link name="link1"/>\n</robot>')
    else:
        text = PLANAR.replace('<joint name="ee_joint"', '<joint name="joint1"')
    assert f"{kind} names 'link1'" in error_of(tmp_path, text) if kind == "link" else \
        "joint names 'joint1'" in error_of(tmp_path, text)


ARMS = ["ur3", "ur5", "ur5_limited", "ur10", "panda", "kinova", "xarm7", "z1", "tiago_arm",
        "solo_leg", "planar_2link", "planar_2link_m10", "planar_3link"]


@pytest.mark.parametrize("name", ARMS)
def test_the_shipped_and_registry_robots_pass(name) -> None:
    check_urdf_file(resolve_urdf(name)[0])


def test_an_axis_element_without_xyz_is_named(tmp_path) -> None:
    msg = error_of(tmp_path, second('<axis xyz="0 0 1"/>', "<axis/>"))
    assert "joint 'joint2' has an <axis> without xyz" in msg


# ---- bounds on every number (urdf_check.MAX_*), limit by limit ------------------------------

def first(old: str, new: str) -> str:
    """PLANAR with the first occurrence of `old` (link1 / joint1) replaced."""
    assert old in PLANAR
    return PLANAR.replace(old, new, 1)


JOINT2_ORIGIN = '<origin xyz="1 0 0" rpy="0 0 0"/>'
LINK1_INERTIAL_ORIGIN = '<origin xyz="0.5 0 0" rpy="0 0 0"/>'


@pytest.mark.parametrize("edit, bound, says", [
    (lambda v: first(JOINT2_ORIGIN, f'<origin xyz="{v} 0 0" rpy="0 0 0"/>'), 1e3,
     "joint 'joint2' <origin> xyz="),
    (lambda v: first(JOINT2_ORIGIN, f'<origin xyz="1 0 0" rpy="0 0 {v}"/>'), 1e3,
     "joint 'joint2' <origin> rpy="),
    (lambda v: second('lower="-6.283185307179586"', f'lower="-{v}"'), 1e20,
     "joint 'joint2' <limit> lower="),
    (lambda v: second('upper="6.283185307179586"', f'upper="{v}"'), 1e20,
     "joint 'joint2' <limit> upper="),
    (lambda v: second('velocity="100"', f'velocity="{v}"'), 1e6,
     "joint 'joint2' <limit> velocity="),
    (lambda v: second('effort="1000"', f'effort="{v}"'), 1e9,
     "joint 'joint2' <limit> effort="),
    (lambda v: second('damping="1.0"', f'damping="{v}"'), 1e6,
     "joint 'joint2' <dynamics> damping="),
    (lambda v: second('friction="0"', f'friction="{v}"'), 1e6,
     "joint 'joint2' <dynamics> friction="),
    (lambda v: second('<mass value="2"/>', f'<mass value="{v}"/>'), 1e6,
     "link 'link2' has a mass of"),
    (lambda v: second('iyy="0.16666666666666666" iyz="0" izz="0.16666666666666666"',
                      f'iyy="{v}" iyz="0" izz="{v}"'), 1e6,
     "link 'link2' <inertia> iyy, izz beyond"),
    (lambda v: second('ixy="0"', f'ixy="{-v}"'), 1e6,
     "link 'link2' <inertia> ixy beyond"),
    (lambda v: first(LINK1_INERTIAL_ORIGIN, f'<origin xyz="0.5 {v} 0" rpy="0 0 0"/>'), 1e3,
     "link 'link1' <inertial><origin> xyz="),
])
def test_a_number_beyond_its_bound_is_named_and_the_bound_itself_passes(
        tmp_path, edit, bound, says) -> None:
    msg = error_of(tmp_path, edit(1e308))  # finite, then overflows in M(q) or the limits
    assert says in msg and "beyond" in msg
    assert says in error_of(tmp_path, edit(1.01 * bound))
    if "ixy" not in says:  # (an ixy of 1e6 breaks positive definiteness, a separate rule)
        check_urdf_file(write(tmp_path, edit(bound)))
