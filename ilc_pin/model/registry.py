"""Robots by name: the repository's planar arms and every URDF of example-robot-data.

The example-robot-data entries are built from the installed package's file list (the
package is data only: its URDFs live under `share/example-robot-data/robots/`). A
scanned URDF is named after its file (`xarm7.urdf` -> `xarm7`, `ur5_robot.urdf` ->
`ur5`; a name two files share gets the package prefix, `anymal_b_simple_anymal`). A few
entries are hand-written: which joints an arm locks by default (Panda's fingers, the
TIAGo arm without its torso, head, hand and wheels), which frame is the tool, and
chains cut from floating-base robots (one solo leg). Every robot loads with a fixed base
(the URDF root is welded to the world), so a leg or a humanoid is a fixed-base chain of
the joints the config keeps active.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from ilc_pin.errors import RobotError

#: The repository's own robots (the paper's planar arms), by name.
ROBOTS_DIR = Path(__file__).resolve().parents[2] / "robots"
LOCAL_ROBOTS: dict[str, str] = {
    "planar_2link": "planar_2link.urdf",
    "planar_2link_m10": "planar_2link_m10.urdf",
    "planar_3link": "planar_3link.urdf",
}

#: example-robot-data packages whose robots float in the world (legged, humanoid, aerial,
#: mobile): listed as floating base; they load with the URDF root fixed.
FLOATING_PACKAGES = frozenset({
    "a1", "alex", "alexander", "anymal_b_simple", "anymal_c_simple", "b1", "bolt", "borinot",
    "cassie", "centauro", "g1", "go1", "go2", "hector", "hextilt", "human", "hyq", "icub",
    "iris", "laikago", "quadruped", "romeo", "simple_humanoid", "solo", "talos_data", "tiago",
    "tiago_pro", "pr2", "baxter"})


@dataclass(frozen=True)
class RegistryEntry:
    """A robot by name. urdf: path below example-robot-data's `robots/` folder (or below
    the repository's `robots/` for `local` entries); locked_joints: joints locked by
    default; active_joints: if given, every other joint is locked instead; end_effector:
    the tool frame ("" : the tip of the moving chain); tcp: the tool centre point frame,
    where the URDF has one (the viewer traces it); floating: the robot has a floating
    base in reality (it is loaded fixed here)."""

    urdf: str
    locked_joints: tuple[str, ...] = ()
    end_effector: str = ""
    active_joints: tuple[str, ...] = ()
    floating: bool = False
    local: bool = False
    tcp: str = ""


_ARM = tuple(f"arm_{i}_joint" for i in range(1, 8))

#: Joint names of grippers, fingers and jaws: locked by default on every registry robot
#: without hand-written defaults, so that a task-space tool frame does not ride on a jaw
#: that the learner would swing (a hand, whose every joint matches, keeps them all).
GRIPPER_JOINT = re.compile(r"finger|gripper|jaw|claw|thumb|knuckle", re.IGNORECASE)


def gripper_joints(source: str, joints: list[str]) -> tuple[str, ...]:
    """The joints of registry robot `source` locked by the gripper rule (none for a
    hand-written or local entry, a URDF path, or a robot that is all hand)."""
    e = entry(source)
    if e is None or e.local or source in HAND_WRITTEN:
        return ()
    found = tuple(j for j in joints if GRIPPER_JOINT.search(j))
    return found if len(found) < len(joints) else ()

#: Hand-written entries: they win over scanned names and hide the file they use (unless
#: they cut a chain out of it with active_joints: `solo` stays, `solo_leg` is one leg).
HAND_WRITTEN: dict[str, RegistryEntry] = {
    "ur3": RegistryEntry("ur_description/urdf/ur3_robot.urdf", end_effector="tool0"),
    "ur5": RegistryEntry("ur_description/urdf/ur5_robot.urdf", end_effector="tool0"),
    "ur5_limited": RegistryEntry(
        "ur_description/urdf/ur5_joint_limited_robot.urdf", end_effector="tool0"),
    "ur10": RegistryEntry("ur_description/urdf/ur10_robot.urdf", end_effector="tool0"),
    "panda": RegistryEntry(
        "panda_description/urdf/panda.urdf",
        locked_joints=("panda_finger_joint1", "panda_finger_joint2"),
        end_effector="panda_hand", tcp="panda_hand_tcp"),
    "xarm7": RegistryEntry("xarm_description/urdf/xarm7.urdf", end_effector="link_eef"),
    "kinova": RegistryEntry("kinova_description/robots/kinova.urdf",
                            end_effector="j2s6s200_end_effector"),
    # The 7 arm joints of TIAGo; the hand stays on (locked): the URDF without it
    # (tiago_no_hand) has a massless last link, i.e. a singular M(q).
    "tiago_arm": RegistryEntry("tiago_description/robots/tiago.urdf", active_joints=_ARM,
                               end_effector="arm_tool_link", floating=True),
    # Solo's front-left leg hanging from the fixed trunk: hip (HFE) and knee (KFE).
    "solo_leg": RegistryEntry("solo_description/robots/solo.urdf",
                              active_joints=("FL_HFE", "FL_KFE"), end_effector="FL_FOOT",
                              floating=True),
}


def _package(urdf: str) -> str:
    top = urdf.split("/", 1)[0]
    return top[:-len("_description")] if top.endswith("_description") else top


def _file_name(urdf: str) -> str:
    stem = Path(urdf).stem.lower().replace("-", "_").replace(".", "_")
    return stem[:-len("_robot")] if stem.endswith("_robot") else stem


@lru_cache(maxsize=1)
def data_package_share() -> Path:
    """The `share` folder holding `example-robot-data/robots/...` (found from the
    installed distribution's metadata)."""
    import importlib.metadata  # here, not at import: it costs start-up time

    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:
        raise RobotError(
            "example-robot-data is not installed; install it with "
            "`pip install example-robot-data` or give a URDF path instead") from exc
    for f in dist.files or ():
        parts = Path(str(f)).parts
        if "example-robot-data" in parts and parts[-1].endswith(".urdf"):
            full = Path(str(dist.locate_file(f)))
            index = parts.index("example-robot-data")
            return full.parents[len(parts) - index - 1]
    raise RobotError("example-robot-data is installed but holds no URDF files; reinstall it")


def data_package_robots() -> Path:
    """example-robot-data's `robots/` folder: registry URDF paths are relative to it."""
    return data_package_share() / "example-robot-data" / "robots"


def _scanned_urdfs() -> list[str]:
    """URDF paths below `robots/` in the installed package, sorted; [] if not installed."""
    import importlib.metadata

    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return []
    out = []
    for f in dist.files or ():
        parts = Path(str(f)).parts
        if parts[-1].endswith(".urdf") and "robots" in parts and "example-robot-data" in parts:
            i = parts.index("example-robot-data")
            if len(parts) > i + 2 and parts[i + 1] == "robots":
                out.append("/".join(parts[i + 2:]))
    return sorted(out)


@lru_cache(maxsize=1)
def registry() -> dict[str, RegistryEntry]:
    """Every robot by name: local planar arms, hand-written entries, then one entry per
    remaining example-robot-data URDF (named after its file)."""
    out = {name: RegistryEntry(f, local=True) for name, f in LOCAL_ROBOTS.items()}
    out.update(HAND_WRITTEN)
    taken = {e.urdf for e in HAND_WRITTEN.values() if not e.active_joints}  # cuts keep it
    files = [f for f in _scanned_urdfs() if f not in taken]
    names = [_file_name(f) for f in files]
    for f, name in zip(files, names):
        if names.count(name) > 1 or name in out:
            name = f"{_package(f)}_{name}"
        out[name] = RegistryEntry(f, floating=_package(f) in FLOATING_PACKAGES)
    return out


def known_robot_names() -> list[str]:
    """All names `load_robot` accepts besides a path, sorted."""
    return sorted(registry())


def is_known_name(name: str) -> bool:
    """True if `load_robot` accepts name as a robot name. The local and hand-written names
    are answered without scanning the installed package's file list."""
    return entry(name) is not None


def entry(name: str) -> RegistryEntry | None:
    """The registry entry of a name, None if unknown (local and hand-written entries
    without scanning the installed package)."""
    if name in LOCAL_ROBOTS:
        return RegistryEntry(LOCAL_ROBOTS[name], local=True)
    if name in HAND_WRITTEN:
        return HAND_WRITTEN[name]
    return registry().get(name)


def entry_path(e: RegistryEntry) -> tuple[Path, list[Path]]:
    """(URDF path, package dirs) of an entry; `RobotError` if its file is missing."""
    if e.local:
        return ROBOTS_DIR / e.urdf, [ROBOTS_DIR]
    share = data_package_share()
    path = data_package_robots() / e.urdf
    if not path.is_file():
        raise RobotError(f"{path} is missing from the installed example-robot-data; "
                         "reinstall it or give a URDF path")
    return path, [share]


def in_data_package(relative: str) -> Path | None:
    """A path like `kinova_description/robots/kinova.urdf` (relative to example-robot-data's
    `robots/` folder, optionally starting with `example-robot-data/robots/`), if it exists."""
    text = relative.replace("\\", "/")
    for prefix in ("example-robot-data/robots/", "robots/"):
        if text.startswith(prefix):
            text = text[len(prefix):]
    if Path(text).is_absolute():
        return None
    try:
        path = data_package_robots() / text
    except RobotError:
        return None
    return path if path.is_file() else None


def unknown_name_message(text: str) -> str:
    """The error for a robot source that is neither a name nor a file."""
    return (f"unknown robot '{text}': not a known name and not a URDF file; give a URDF "
            "path (absolute, relative to the config file, or relative to example-robot-data's "
            "robots/ folder, e.g. 'kinova_description/robots/kinova.urdf'), or one of the "
            f"known robots: {', '.join(known_robot_names())} (`ilc-pin robots` describes them)")


def tool_frame(robot: "Robot") -> str:  # noqa: F821 (a Robot; no import at module level)
    """The registry's tool frame of a robot, else the tip of its moving chain."""
    e = entry(robot.name)
    return e.end_effector if e is not None and e.end_effector else robot.tip_frame()
