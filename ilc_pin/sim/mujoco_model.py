"""A robot's URDF compiled into MuJoCo: an independent engine for the same arm.

MuJoCo (the optional extra `ilc_pin[mujoco]`) is imported lazily, only when a config asks
for it. Import settings, chosen so that MuJoCo's rigid-body model is the URDF's and nothing
else (the test suite checks M(q) and the bias forces against Pinocchio to 1e-8):

- `<visual>` and `<collision>` elements are removed before compiling: MuJoCo cannot read
  every mesh format of a URDF (.dae), and the arm needs no contacts. Without geoms there is
  no collision at all; inertias come from each link's `<inertial>` only.
- `<mujoco><compiler .../></mujoco>` is added with `fusestatic="false"` (links behind fixed
  joints stay bodies, as Pinocchio's frames), `balanceinertia="false"`,
  `inertiafromgeom="false"`, `boundmass="0"`, `boundinertia="0"` (no inertia is invented
  or changed), `discardvisual="true"`, `angle="radian"`, `autolimits="true"`.
- Locked joints (the Panda's fingers) become `fixed` joints at their zero position, which is
  where Pinocchio locks them (its neutral configuration).
- Inertia changes and payloads of the robot config are written into the URDF text before
  compiling (a payload is a new link on a fixed joint); joint damping is set from the
  Pinocchio model's `damping` after compiling; gravity from its gravity vector.
- URDF joint limits stay MuJoCo joint limits (a constraint, as on a real arm's end stops).

Joint order: MuJoCo's joints are matched to Pinocchio's by name; `qpos_index[i]` and
`dof_index[i]` are where Pinocchio's joint i lives in MuJoCo's qpos and qvel. Only joints
with one coordinate (revolute, prismatic) are supported (nq == nv).
"""

from __future__ import annotations

import importlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from types import ModuleType
from typing import Any, Sequence

import numpy as np

from ilc_pin.errors import ConfigError, RobotError
from ilc_pin.model.robot import Robot

#: The compiler options added to the URDF (see the module docstring).
COMPILER = {"fusestatic": "false", "balanceinertia": "false", "inertiafromgeom": "false",
            "boundmass": "0", "boundinertia": "0", "discardvisual": "true",
            "angle": "radian", "autolimits": "true"}

#: MuJoCo integrators by config name.
INTEGRATORS = {"rk4": "mjINT_RK4", "implicitfast": "mjINT_IMPLICITFAST",
               "implicit": "mjINT_IMPLICIT", "euler": "mjINT_EULER"}


class MissingExtraError(ConfigError):
    """An optional extra that the configuration asks for is not installed."""


def import_mujoco(what: str = "plant type 'mujoco'") -> ModuleType:
    """The `mujoco` module, or `MissingExtraError` saying how to install it."""
    try:
        return importlib.import_module("mujoco")
    except ImportError as exc:
        raise MissingExtraError(
            f"{what} needs the MuJoCo simulator, which is not installed ({exc}). Install the "
            "optional extra with `pip install 'ilc_pin[mujoco]'` (it adds the PyPI package "
            "`mujoco`), or choose another plant type (torque, kinematic, external)") from None


def urdf_for_mujoco(robot: Robot, inertia: Sequence[Any] = (), payloads: Sequence[Any] = ()
                    ) -> str:
    """The robot's URDF text as MuJoCo compiles it (see the module docstring).

    inertia: items with .link, .scale, .mass (as `RobotCfg.inertia`); payloads: items with
    .frame, .mass, .offset (as `RobotCfg.payloads`)."""
    root = ET.parse(robot.urdf_path).getroot()
    links = {link.get("name"): link for link in root.findall("link")}
    joints = {j.get("name"): j for j in root.findall("joint")}
    for link in links.values():
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    for name in robot.locked_joints:
        joints[name].set("type", "fixed")
    for o in inertia:
        _scale_inertial(links[o.link], o.scale, o.mass)
    for i, p in enumerate(payloads):
        parent = p.frame if p.frame in links else joints[p.frame].find("child").get("name")
        _add_payload(root, parent, f"ilc_pin_payload_{i}", p.mass, p.offset)
    for old in root.findall("mujoco"):
        root.remove(old)
    ET.SubElement(ET.SubElement(root, "mujoco"), "compiler", COMPILER)
    return ET.tostring(root, encoding="unicode")


def _scale_inertial(link: ET.Element, scale: float | None, mass: float | None) -> None:
    inertial = link.find("inertial")
    m = inertial.find("mass")
    s = scale if scale is not None else mass / float(m.get("value"))
    m.set("value", repr(float(m.get("value")) * s))
    tensor = inertial.find("inertia")
    for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
        tensor.set(key, repr(float(tensor.get(key, "0")) * s))


def _add_payload(root: ET.Element, parent: str, name: str, mass: float,
                 offset: Sequence[float]) -> None:
    """A point mass (with the tiny inertia Pinocchio's payload has) on a fixed joint."""
    link = ET.SubElement(root, "link", name=name)
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz=" ".join(repr(float(x)) for x in offset))
    ET.SubElement(inertial, "mass", value=repr(float(mass)))
    ET.SubElement(inertial, "inertia", ixx="1e-9", iyy="1e-9", izz="1e-9",
                  ixy="0", ixz="0", iyz="0")
    joint = ET.SubElement(root, "joint", name=name + "_joint", type="fixed")
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=name)


@dataclass
class MujocoArm:
    """A compiled MuJoCo model of a robot with the index maps to Pinocchio's joint order.

    State in Pinocchio's order: q, v shape (nv,) [rad, rad/s]."""

    mujoco: ModuleType
    model: Any
    data: Any
    joint_names: list[str]
    qpos_index: np.ndarray
    dof_index: np.ndarray

    @property
    def nv(self) -> int:
        return len(self.joint_names)

    def set_state(self, q: np.ndarray, v: np.ndarray) -> None:
        self.data.qpos[self.qpos_index] = q
        self.data.qvel[self.dof_index] = v

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.data.qpos[self.qpos_index].copy(), self.data.qvel[self.dof_index].copy()

    def forward(self, q: np.ndarray, v: np.ndarray) -> None:
        self.set_state(q, v)
        self.mujoco.mj_forward(self.model, self.data)

    def M(self, q: np.ndarray) -> np.ndarray:
        """MuJoCo's joint-space inertia (with armature), shape (nv, nv) [kg m^2]."""
        self.forward(q, np.zeros(self.nv))
        full = np.zeros((self.model.nv, self.model.nv))
        self.mujoco.mj_fullM(self.model, self.data, full)
        return full[np.ix_(self.dof_index, self.dof_index)]

    def bias(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """MuJoCo's bias forces C(q, v) v + g(q) (`qfrc_bias`), shape (nv,) [N m]."""
        self.forward(q, v)
        return self.data.qfrc_bias[self.dof_index].copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """g(q) of MuJoCo's model, shape (nv,) [N m]."""
        return self.bias(q, np.zeros(self.nv))


def compile_arm(robot: Robot, inertia: Sequence[Any] = (), payloads: Sequence[Any] = (),
                timestep: float = 1e-3, integrator: str = "rk4",
                gravity: Sequence[float] | None = None,
                gravity_compensation: bool = False) -> MujocoArm:
    """Compile `robot`'s URDF into MuJoCo (`urdf_for_mujoco`) with the given physics
    timestep [s] and integrator (a key of INTEGRATORS); damping from the robot's Pinocchio
    model, gravity [m/s^2] too unless given. gravity_compensation: the robot adds its own
    g(q) to every torque (MuJoCo's body `gravcomp` = 1, from MuJoCo's own, true model;
    it must be set before compiling, hence the `MjSpec`)."""
    mujoco = import_mujoco()
    if robot.nq != robot.nv:
        raise ConfigError(f"plant type 'mujoco' supports revolute and prismatic joints only; "
                          f"'{robot.name}' has nq = {robot.nq} != nv = {robot.nv} "
                          "(continuous or floating joints)")
    try:
        spec = mujoco.MjSpec.from_string(urdf_for_mujoco(robot, inertia, payloads))
        for body in spec.bodies:
            body.gravcomp = 1.0 if gravity_compensation else 0.0
        model = spec.compile()
    except Exception as exc:  # MuJoCo raises ValueError or its own error types
        raise RobotError(f"MuJoCo cannot compile the URDF of '{robot.name}' "
                         f"({robot.urdf_path}): {exc}") from None
    names = robot.joint_names
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
    missing = [n for n, i in zip(names, ids) if i < 0]
    if missing or model.nv != robot.nv:
        raise RobotError(f"MuJoCo's model of '{robot.name}' has joints "
                         f"{[model.joint(i).name for i in range(model.njnt)]}, Pinocchio's "
                         f"{names}; they must match (missing in MuJoCo: {missing})")
    model.opt.timestep = float(timestep)
    model.opt.integrator = getattr(mujoco.mjtIntegrator, INTEGRATORS[integrator])
    model.opt.gravity[:] = np.asarray(robot.model.gravity.linear if gravity is None
                                      else gravity, float)
    dof = np.array([model.jnt_dofadr[i] for i in ids])
    model.dof_damping[dof] = robot.damping
    data = mujoco.MjData(model)
    return MujocoArm(mujoco, model, data, names,
                     np.array([model.jnt_qposadr[i] for i in ids]), dof)
