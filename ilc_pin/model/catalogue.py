"""What each registry robot is: loaded with Pinocchio and described for `ilc-pin robots`."""

from __future__ import annotations

from dataclasses import dataclass

from ilc_pin.model.registry import entry_path, registry
from ilc_pin.model.robot import Robot, _locked, reduced_model


@dataclass(frozen=True)
class RobotInfo:
    """One row of `ilc-pin robots`: dof = nv after the default locking; tool: the
    entry's tool frame or the tip of the moving chain; problem: why it cannot load."""

    name: str
    dof: int | None
    floating: bool
    tool: str
    urdf: str
    problem: str = ""


def describe(name: str) -> RobotInfo:
    """Load one registry robot with Pinocchio (no URDF validation) and describe it."""
    import pinocchio as pin

    e = registry()[name]
    try:
        path, dirs = entry_path(e)
        model = pin.buildModelFromUrdf(str(path))
        locked = _locked(model, name, None, None, e.locked_joints, e.active_joints)
        if locked:
            model = reduced_model(model, locked)
        robot = Robot(name, path, dirs, model, locked)
        tool = e.end_effector or robot.tip_frame()
        return RobotInfo(name, robot.nv, e.floating, tool, e.urdf)
    except Exception as exc:  # a broken file in the data package: say so, keep listing
        return RobotInfo(name, None, e.floating, "", e.urdf, str(exc).splitlines()[0])
