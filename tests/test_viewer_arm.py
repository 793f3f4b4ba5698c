"""The arm as the page receives it: a kinematic tree whose forward kinematics (done here in
numpy as the page does it in JavaScript) is Pinocchio's, and decimated meshes within the
face budget, each sent once."""

from __future__ import annotations

import base64

import numpy as np
import pinocchio as pin
import pytest

from ilc_pin.config.sections import RobotCfg
from ilc_pin.model.build import build_robot
from ilc_pin.viewer.arm import FACE_BUDGET, MIN_PART_FACES, kinematics, parts


def _robot(name: str):
    return build_robot(RobotCfg.validate({"source": name}))


def _motion(j: dict, q: np.ndarray) -> np.ndarray:
    """The page's joint motion: rotation about / translation along the joint axis."""
    a = np.asarray(j["axis"])
    T = np.eye(4)
    if j["type"] == "P":
        T[:3, 3] = a * q[j["iq"]]
        return T
    angle = q[j["iq"]] if j["type"] == "R" else np.arctan2(q[j["iq"] + 1], q[j["iq"]])
    T[:3, :3] = pin.exp3(a * angle)
    return T


def _page_fk(joints: list[dict], q: np.ndarray) -> list[np.ndarray]:
    out = [np.eye(4)]
    for j in joints:
        placement = np.array(j["placement"]).reshape(4, 4).T  # column-major, as three.js
        out.append(out[j["parent"]] @ placement @ _motion(j, q))
    return out


@pytest.mark.parametrize("name", ["ur5", "panda", "planar_2link"])
def test_the_pages_forward_kinematics_is_pinocchios(name: str) -> None:
    robot = _robot(name)
    joints = kinematics(robot)
    data = robot.model.createData()
    np.random.seed(3)  # pin.randomConfiguration draws from numpy's global generator
    for _ in range(5):
        q = pin.randomConfiguration(robot.model, -np.pi * np.ones(robot.nq), np.pi * np.ones(robot.nq))
        pin.forwardKinematics(robot.model, data, q)
        for oMi, expected in zip(_page_fk(joints, q), data.oMi):
            np.testing.assert_allclose(oMi, expected.homogeneous, atol=1e-12)


@pytest.mark.parametrize("name, original", [("ur5", 95_694), ("panda", 134_924)])
def test_meshes_are_decimated_to_the_face_budget_and_each_file_is_sent_once(
        name: str, original: int) -> None:
    drawn = parts(_robot(name))
    assert drawn["faces"] <= FACE_BUDGET + MIN_PART_FACES * len(drawn["meshes"])
    assert drawn["faces"] < original / 2.5
    for mesh in drawn["meshes"]:
        n_vertices = len(base64.b64decode(mesh["vertices"])) // 12
        faces = np.frombuffer(base64.b64decode(mesh["faces"]),
                              np.uint16 if mesh["index"] == "u2" else np.uint32)
        assert faces.max() < n_vertices and len(faces) % 3 == 0
    used = [tuple(p["meshes"]) for p in drawn["parts"]]
    if name == "panda":  # both fingers draw finger.dae: one copy of its meshes
        fingers = [tuple(p["meshes"]) for p in drawn["parts"] if "finger" in p["name"]]
        assert len(fingers) == 2 and fingers[0] == fingers[1]
    assert sorted({i for u in used for i in u}) == list(range(len(drawn["meshes"])))


def test_collada_parts_keep_their_material_colours() -> None:
    colours = {tuple(m["color"]) for m in parts(_robot("ur5"))["meshes"]}
    assert len(colours) >= 3  # the UR5's grey links, dark joints and blue caps


def test_a_box_arm_is_meshed_at_its_urdf_size_in_its_urdf_colours() -> None:
    drawn = parts(_robot("planar_2link"))
    boxes = [m for m in drawn["meshes"] if np.allclose(np.ptp(np.frombuffer(
        base64.b64decode(m["vertices"]), "<f4").reshape(-1, 3), axis=0), [1.0, 0.05, 0.05],
        atol=1e-6)]
    assert sorted(tuple(m["color"]) for m in boxes) == [(0.15, 0.4, 0.8, 1.0),
                                                        (0.9, 0.45, 0.1, 1.0)]


def test_the_decimated_arm_is_kept_in_the_cache_and_a_damaged_entry_is_rebuilt(
        tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("ILC_PIN_CACHE", str(tmp_path / "cache"))
    robot = _robot("planar_2link")
    first = parts(robot)
    (entry,) = (tmp_path / "cache" / "viewer").glob("arm_*.json")
    again = parts(robot)
    assert again["meshes"] == first["meshes"] and again["parts"] == first["parts"]
    entry.write_text("{ not json")
    rebuilt = parts(robot)
    assert rebuilt["meshes"] == first["meshes"]
    assert entry.read_text().startswith("{\"meshes\"")
