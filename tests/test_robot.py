"""The model layer (ilc_pin.model.robot) against closed forms, URDF parsers and bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yourdfpy

import planar_closed_form as cf
from ilc_pin.errors import RobotError
from ilc_pin.model.registry import HAND_WRITTEN, LOCAL_ROBOTS, ROBOTS_DIR
from ilc_pin.model.registry import known_robot_names
from ilc_pin.model.robot import InertiaOverride, Payload, load_robot

RNG = np.random.default_rng(7)
STATES = [(RNG.uniform(-np.pi, np.pi, 2), RNG.uniform(-3, 3, 2), RNG.uniform(-40, 40, 2))
          for _ in range(20)]


@pytest.mark.parametrize(("name", "mass"), [("planar_2link", 2.0), ("planar_2link_m10", 10.0)])
@pytest.mark.parametrize("g", [0.0, 9.81])
def test_M_n_and_forward_dynamics_match_the_closed_form_planar_2link(name, mass, g) -> None:
    robot = load_robot(name, gravity=(0.0, -g, 0.0))
    for q, v, tau in STATES:
        np.testing.assert_allclose(robot.M(q), cf.mass_matrix(q, [mass] * 2, [1, 1]), atol=1e-9)
        np.testing.assert_allclose(robot.n(q, v),
                                   cf.nonlinear_effects(q, v, [mass] * 2, [1, 1], 1.0, g),
                                   atol=1e-9)
        np.testing.assert_allclose(robot.forward_dynamics(q, v, tau),
                                   cf.forward_dynamics(q, v, tau, [mass] * 2, [1, 1], 1.0, g),
                                   atol=1e-9)


def test_forward_dynamics_inverts_M_and_n() -> None:
    robot = load_robot("panda")
    q, v, tau = robot.neutral() + 0.3, np.full(7, 0.5), np.arange(7.0)
    a = robot.forward_dynamics(q, v, tau)
    np.testing.assert_allclose(robot.M(q) @ a + robot.n(q, v), tau, atol=1e-9)


def test_a_mass_override_turns_the_2kg_arm_into_the_10kg_arm() -> None:
    overridden = load_robot("planar_2link", inertia_overrides=[
        InertiaOverride("link1", mass=10.0), InertiaOverride("link2", scale=5.0)])
    reference = load_robot("planar_2link_m10")
    for q, v, _ in STATES:
        np.testing.assert_allclose(overridden.M(q), reference.M(q), atol=1e-12)
        np.testing.assert_allclose(overridden.n(q, v), reference.n(q, v), atol=1e-12)


def test_overrides_build_a_new_model_and_leave_others_untouched() -> None:
    plain = load_robot("planar_2link")
    heavy = load_robot("planar_2link", payloads=[Payload("ee", 1.0)], damping={"joint1": 3.0})
    q = np.array([0.3, -0.2])
    assert heavy.model is not plain.model
    np.testing.assert_allclose(plain.M(q), cf.mass_matrix(q, [2, 2], [1, 1]), atol=1e-12)
    assert heavy.M(q)[0, 0] > plain.M(q)[0, 0] + 0.9  # a 1 kg point mass near 2 m reach
    assert heavy.damping.tolist() == [3.0, 1.0]


NAMED = sorted(LOCAL_ROBOTS) + sorted(n for n in HAND_WRITTEN if n != "kinova")


@pytest.mark.parametrize("name", NAMED)
def test_yourdfpy_and_pinocchio_agree_on_joints_and_limits(name: str) -> None:
    robot = load_robot(name)
    urdf = yourdfpy.URDF.load(str(robot.urdf_path), build_scene_graph=False, load_meshes=False)
    names = [j for j in urdf.actuated_joint_names if j not in robot.locked_joints]
    assert robot.joint_names == names
    joints = [urdf.joint_map[j] for j in names]
    lim = robot.limits
    np.testing.assert_allclose(lim.q_min, [j.limit.lower for j in joints])
    np.testing.assert_allclose(lim.q_max, [j.limit.upper for j in joints])
    np.testing.assert_allclose(lim.v_max, [j.limit.velocity for j in joints])
    np.testing.assert_allclose(lim.tau_max, [j.limit.effort for j in joints])
    damping = [float(j.dynamics.damping) if j.dynamics is not None and j.dynamics.damping
               else 0.0 for j in joints]
    np.testing.assert_allclose(robot.damping, damping)


def test_panda_loads_by_name_with_its_fingers_locked() -> None:
    robot = load_robot("panda")
    assert robot.nv == 7 and "panda_finger_joint1" not in robot.joint_names


def test_frame_jacobian_derivative_matches_a_finite_difference() -> None:
    robot = load_robot("ur5")
    q, v, h = robot.neutral() + 0.4, np.linspace(-1, 1, 6), 1e-6
    fd = (robot.jacobian(q + h * v, "tool0") - robot.jacobian(q - h * v, "tool0")) / (2 * h)
    np.testing.assert_allclose(robot.jacobian_dot(q, v, "tool0"), fd, atol=1e-7)


def test_an_unknown_robot_name_lists_the_known_ones() -> None:
    with pytest.raises(RobotError, match="give a URDF path .*relative to example-robot-data.*"
                       "known robots: .*panda.*solo_leg.*ur5.*xarm7"):
        load_robot("ur55")
    assert {"ur5", "panda", "planar_2link"} <= set(known_robot_names())


def test_a_missing_urdf_is_named(tmp_path) -> None:
    with pytest.raises(RobotError, match="not found: .*nothere.urdf"):
        load_robot(tmp_path / "nothere.urdf")


def test_a_malformed_urdf_is_a_clear_error(tmp_path) -> None:
    path = tmp_path / "broken.urdf"
    path.write_text('<robot name="x"><link name="a"></robot')
    with pytest.raises(RobotError, match="malformed URDF .*not well-formed XML"):
        load_robot(path)


def test_an_invalid_urdf_names_the_problem(tmp_path) -> None:
    path = tmp_path / "nolimit.urdf"
    path.write_text('<robot name="x"><link name="a"/><link name="b"/>'
                    '<joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
                    '<axis xyz="0 0 1"/></joint></robot>')
    with pytest.raises(RobotError, match="invalid URDF .*limit"):
        load_robot(path)


def test_an_unknown_frame_lists_the_frames() -> None:
    robot = load_robot("planar_2link")
    with pytest.raises(RobotError, match="frame 'tool' not in .*frames: .*ee"):
        robot.jacobian(np.zeros(2), "tool")


def test_an_override_on_an_unknown_link_lists_links_with_inertia() -> None:
    with pytest.raises(RobotError, match="link 'link9' .*link1, link2"):
        load_robot("planar_2link", inertia_overrides=[InertiaOverride("link9", scale=2.0)])


@pytest.mark.parametrize("name", sorted(HAND_WRITTEN))
def test_every_hand_written_robot_loads_with_its_end_effector_frame(name: str) -> None:
    robot = load_robot(name)
    assert robot.nv >= 2 and robot.frame_id(HAND_WRITTEN[name].end_effector) >= 0


def test_a_urdf_given_by_path_finds_its_package_meshes() -> None:
    """package://example-robot-data/... resolves for a URDF path, not only for a name."""
    path = load_robot("ur5").urdf_path
    robot = load_robot(path)
    geom = robot.visual_model()
    assert geom.ngeoms > 0
    assert all(Path(g.meshPath).is_file() for g in geom.geometryObjects if g.meshPath)


def test_a_urdf_loaded_again_is_built_once_and_each_robot_owns_its_model(monkeypatch) -> None:
    import pinocchio as pin

    load_robot("planar_3link")  # built (or found built) before counting
    built = []
    real = pin.buildModelFromUrdf
    monkeypatch.setattr(pin, "buildModelFromUrdf", lambda *a: built.append(a) or real(*a))
    learner = load_robot("planar_3link")
    plant = load_robot("planar_3link", payloads=[Payload("link3", 1.5, (0.1, 0.0, 0.0))])
    assert built == []  # the same content: copied, not parsed again
    assert learner.model is not plant.model
    fresh = load_robot("planar_3link")
    masses = [sum(i.mass for i in r.model.inertias) for r in (learner, plant, fresh)]
    assert masses[1] == pytest.approx(masses[0] + 1.5) and masses[2] == masses[0]


def test_a_urdf_rewritten_in_place_is_checked_and_built_again(tmp_path) -> None:
    text = (Path(__file__).parent.parent / "robots" / "planar_2link.urdf").read_text()
    path = tmp_path / "arm.urdf"
    path.write_text(text)
    assert '<mass value="2"/>' in text
    before = sum(i.mass for i in load_robot(path).model.inertias)
    path.write_text(text.replace('<mass value="2"/>', '<mass value="3"/>', 1))
    assert sum(i.mass for i in load_robot(path).model.inertias) == pytest.approx(before + 1)
    path.write_text(text.replace('<mass value="2"/>', '<mass value="-1"/>', 1))
    with pytest.raises(RobotError):
        load_robot(path)


def test_a_urdf_check_stamp_is_keyed_by_the_checkers_own_code(tmp_path, monkeypatch) -> None:
    """The stamp of a passed URDF check hashes urdf_check.py and check_urdf themselves (no
    hand-bumped version): a changed checker finds no stamp and checks the file again."""
    import hashlib
    import inspect
    import shutil

    from ilc_pin.model import robot as robot_module

    monkeypatch.setenv("ILC_PIN_CACHE", str(tmp_path / "cache"))
    urdf = Path(shutil.copy(ROBOTS_DIR / "planar_2link.urdf", tmp_path / "arm.urdf"))
    code = hashlib.sha256((Path(robot_module.__file__).parent / "urdf_check.py").read_bytes())
    code.update(inspect.getsource(robot_module.check_urdf).encode())
    assert robot_module.checker_digest() == code.hexdigest()
    stamp = robot_module.urdf_stamp(urdf)
    robot_module.validate_urdf(urdf)
    assert stamp.is_file()
    checked: list[Path] = []
    monkeypatch.setattr(robot_module, "check_urdf", checked.append)
    robot_module.validate_urdf(urdf)
    assert checked == []  # the same checker trusts its stamp
    monkeypatch.setattr(robot_module, "checker_digest", lambda: "another checker")
    assert robot_module.urdf_stamp(urdf) != stamp
    robot_module.validate_urdf(urdf)
    assert checked == [urdf]


# ---- config changes of the model stay within the URDF check's bounds ----------------------

@pytest.mark.parametrize("value, ok", [(1e308, False), (1.01e6, False), (-1.0, False),
                                       (1e6, True), (0.0, True)])
def test_a_damping_change_is_bounded_like_the_urdf_s(value, ok) -> None:
    if ok:
        robot = load_robot("planar_2link", damping={"joint1": value})
        assert robot.damping[0] == value
        return
    with pytest.raises(RobotError) as info:  # 1e308 gave LinAlgError in the plant's set-up
        load_robot("planar_2link", damping={"joint1": value})
    assert "damping of joint 'joint1'" in str(info.value)
    assert info.value.field == "damping.joint1"


@pytest.mark.parametrize("change, field", [
    ({"payloads": [Payload("link2", 1e308)]}, "payloads[0].mass"),
    ({"payloads": [Payload("link2", 1.0, (1e308, 0.0, 0.0))]}, "payloads[0].offset"),
    ({"inertia_overrides": [InertiaOverride("link1", scale=1e308)]}, "inertia[0].scale"),
    ({"inertia_overrides": [InertiaOverride("link1", mass=2e6)]}, "inertia[0].mass"),
])
def test_an_absurd_payload_or_inertia_change_names_its_field(change, field) -> None:
    with pytest.raises(RobotError) as info:
        load_robot("planar_2link", **change)
    assert info.value.field == field
    assert "beyond" in str(info.value) or "at most" in str(info.value)
