"""What each registry robot is: loaded with Pinocchio and described for `ilc-pin robots`."""

from __future__ import annotations

import re
from dataclasses import dataclass

from ilc_pin.errors import RobotError
from ilc_pin.model.registry import ROBOTS_DIR, data_package_robots, entry_path, registry
from ilc_pin.model.robot import Robot, _locked, reduced_model


@dataclass(frozen=True)
class RobotInfo:
    """One row of `ilc-pin robots`: dof = nv after the default locking (`locked`: the
    joints locked by default); tool: the entry's tool frame or the tip of the moving chain;
    problem: why Pinocchio cannot load it; unusable: why `load_robot` refuses it (the
    URDF's tree and physics check)."""

    name: str
    dof: int | None
    floating: bool
    tool: str
    urdf: str
    problem: str = ""
    locked: tuple[str, ...] = ()
    unusable: str = ""


def describe(name: str) -> RobotInfo:
    """Load one registry robot with Pinocchio, check its URDF's tree and physics (not the
    yourdfpy parse) and describe it. What urdfdom prints is captured, not shown."""
    import pinocchio as pin

    from ilc_pin.model.urdf_check import check_urdf_file, native_stderr

    e = registry()[name]
    try:
        path, dirs = entry_path(e)
        with native_stderr():
            model = pin.buildModelFromUrdf(str(path))
        locked = _locked(model, name, None, None, e.locked_joints, e.active_joints)
        if locked:
            model = reduced_model(model, locked)
        robot = Robot(name, path, dirs, model, locked)
        tool = e.end_effector or robot.tip_frame()
    except Exception as exc:  # a broken file in the data package: say so, keep listing
        return RobotInfo(name, None, e.floating, "", e.urdf, _short(exc))
    try:
        check_urdf_file(path)
    except RobotError as exc:
        return RobotInfo(name, robot.nv, e.floating, tool, e.urdf, locked=locked,
                         unusable=_short(exc))
    return RobotInfo(name, robot.nv, e.floating, tool, e.urdf, locked=locked)


def _short(exc: Exception) -> str:
    """The first line of an error, with the data package's folder left out."""
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    for folder in (data_package_robots(), ROBOTS_DIR):
        text = text.replace(f"{folder}/", "")
    problems, _, _ = text.partition(". Fix the file")  # the advice after the list
    head, *rest = re.split(r"; (?=(?:link|joint|<\w+>) )", problems)
    more = len(rest)
    listed = re.search(r" \(and (\d+) more\)$", problems)
    if listed:
        more += int(listed.group(1))
        head = head.removesuffix(listed.group(0))
    if more:
        head += f" (and {more} more problem{'s' if more > 1 else ''})"
    return head
