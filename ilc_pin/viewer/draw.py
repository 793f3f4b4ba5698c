"""A replay as a list of meshcat commands, built once, then sent to a live server or written
into a static page (`html.py`). This module imports meshcat; nothing imports it eagerly.

Scene tree (meshcat paths below /meshcat):

    ilc/robot/visuals/<geometry>   the arm (URDF visual geometry), animated
    ilc/ghost/visuals/<geometry>   translucent arm at the reference joints (joint runs only)
    ilc/paths/reference            reference path of the end-effector frame (green tube)
    ilc/paths/iteration_<i>        traced path of iteration i (red -> blue tubes)

The whole /meshcat tree is shifted so that the middle of the view (arm and paths) is at the
origin, the only point meshcat's camera can orbit. Animated nodes are the groups at these
paths; meshes live in their `<object>` child, so a browser that connects late (and receives
the animation before the meshes) still animates.
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

with warnings.catch_warnings():  # meshcat 0.3.2 imports pyzmq's deprecated zmq.eventloop
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat
    import meshcat.geometry as mg
    from meshcat.animation import Animation
    from pinocchio.visualize import MeshcatVisualizer

from ilc_pin.model.robot import Robot
from ilc_pin.viewer.geometry import (REFERENCE_RGB, frame_points, rgb_int, trace_colors, tube,
                                     view_direction)
from ilc_pin.viewer.scene import Replay
from ilc_pin.viewer.timeline import Timeline

log = logging.getLogger(__name__)

ROBOT = "ilc/robot"
GHOST = "ilc/ghost"
PATHS = "ilc/paths"
GHOST_OPACITY = 0.3
REFERENCE_OPACITY = 0.45
BACKGROUND = ((0.97, 0.97, 0.98), (0.80, 0.83, 0.88))  # top, bottom (RGB in [0, 1])


class Recorder:
    """Stands in for a meshcat window: keeps every command in its lowered (dict) form."""

    def __init__(self) -> None:
        self.commands: list[dict[str, Any]] = []

    def send(self, command: Any) -> None:
        self.commands.append(command.lower())


@dataclass(frozen=True)
class ReplayScene:
    """The commands that draw and animate a replay, and where things are in the scene.

    Paths are meshcat paths ("/meshcat/ilc/robot"); `trace_paths[i]` is segment i's path.
    """

    replay: Replay
    timeline: Timeline
    commands: list[dict[str, Any]]
    robot_path: str
    ghost_path: str | None
    reference_path: str
    trace_paths: tuple[str, ...]
    colors: tuple[tuple[float, float, float], ...]


class _Meshes(MeshcatVisualizer):  # type: ignore[misc]
    """Pinocchio's meshcat loader, except that mesh files become plain triangle meshes
    (through trimesh) when `own_materials` is off or the file is not Collada: STL files often
    carry zero normals (the UR5's do), which meshcat draws black, and meshcat 0.3.2 ignores
    any colour given to a Collada object (it uses the file's materials)."""

    own_materials = True

    def loadMeshFromFile(self, geometry_object: pin.GeometryObject) -> object:
        path = Path(geometry_object.meshPath)
        if self.own_materials and path.suffix.lower() == ".dae":
            return super().loadMeshFromFile(geometry_object)
        try:
            import trimesh

            mesh = trimesh.load(str(path), force="mesh")
            return mg.TriangularMeshGeometry(np.asarray(mesh.vertices), np.asarray(mesh.faces))
        except Exception as exc:  # e.g. Collada without pycollada: the file's own look
            log.warning("trimesh cannot read %s (%s); drawing it with meshcat's loader",
                        path, exc)
            return super().loadMeshFromFile(geometry_object)


class _OneColour(_Meshes):
    own_materials = False


class _Arm:
    """One drawn copy of the robot: loads its geometry, then gives node poses at q.

    rgba None: the URDF's own colours and materials; else one colour for every part.
    """

    def __init__(self, vis: meshcat.Visualizer, robot: Robot, geom: pin.GeometryModel,
                 root: str, rgba: tuple[float, float, float, float] | None = None) -> None:
        kind = _Meshes if rgba is None else _OneColour
        self.viz = kind(robot.model, None, geom)
        self.viz.initViewer(viewer=vis)
        self.viz.loadViewerModel(rootNodeName=root, visual_color=rgba and list(rgba))
        self.vis = vis
        self.names = [self.viz.getViewerNodeName(o, pin.GeometryType.VISUAL)
                      for o in geom.geometryObjects]
        self.scales = [np.asarray(o.meshScale, float) for o in geom.geometryObjects]
        self.corners = [_box_corners(o) for o in geom.geometryObjects]

    def outline(self, q: np.ndarray) -> np.ndarray:
        """World corners of every part's bounding box at configuration q, shape (K, 3) [m]."""
        return np.vstack([c @ T[:3, :3].T + T[:3, 3] for c, T in zip(self.corners, self.poses(q))])

    def poses(self, q: np.ndarray) -> list[np.ndarray]:
        """World pose (4, 4) of each geometry node at configuration q, without mesh scale."""
        viz = self.viz
        pin.forwardKinematics(viz.model, viz.data, q)
        pin.updateGeometryPlacements(viz.model, viz.data, viz.visual_model, viz.visual_data)
        return [m.homogeneous for m in viz.visual_data.oMg]

    def place(self, q: np.ndarray) -> None:
        """Set the static pose (and mesh scale) of every node."""
        for name, pose, scale in zip(self.names, self.poses(q), self.scales):
            scaled = pose.copy()
            scaled[:3, :3] = pose[:3, :3] @ np.diag(scale)
            self.vis[name].set_transform(scaled)


def _box_corners(obj: pin.GeometryObject) -> np.ndarray:
    """The 8 corners of a part's bounding box in its own frame (its origin if unknown)."""
    try:
        obj.geometry.computeLocalAABB()
        lo, hi = np.asarray(obj.geometry.aabb_local.min_), np.asarray(obj.geometry.aabb_local.max_)
    except Exception:  # a geometry type without a bounding box
        return np.zeros((1, 3))
    return np.array([[(lo, hi)[i >> k & 1][k] for k in range(3)] for i in range(8)])


def build_scene(replay: Replay, timeline: Timeline, play: bool = True) -> ReplayScene:
    """All commands for the replay: arm, ghost, paths, camera and the animation."""
    recorder = Recorder()
    vis = meshcat.Visualizer(window=recorder)
    arm = _Arm(vis, replay.robot, replay.robot.visual_model(), ROBOT)
    ghost = (_Arm(vis, replay.robot, ghost_geometry(replay.robot), GHOST,
                  (*REFERENCE_RGB, GHOST_OPACITY)) if replay.q_ref is not None else None)
    colors = tuple(trace_colors(len(replay.segments)))
    radius = 0.008 * _extent(replay)
    _draw_tube(vis[f"{PATHS}/reference"], replay.reference_path, 1.5 * radius, REFERENCE_RGB,
               REFERENCE_OPACITY)
    traces = []
    for s, color in zip(replay.segments, colors):
        traces.append(f"{PATHS}/iteration_{s.index}")
        _draw_tube(vis[traces[-1]], s.path, radius, color)
    _style(vis, replay, arm)
    _animate(vis, replay, timeline, arm, ghost, play)
    full = lambda p: f"/meshcat/{p}"  # noqa: E731
    return ReplayScene(replay, timeline, recorder.commands, full(ROBOT),
                       full(GHOST) if ghost else None, full(f"{PATHS}/reference"),
                       tuple(full(p) for p in traces), colors)


def ghost_geometry(robot: Robot) -> pin.GeometryModel:
    """The URDF's collision geometry when it has any (much lighter than visual meshes: 0.3
    instead of 6.6 MB for the UR5, and a see-through arm needs no detail), else its visual."""
    full = pin.buildModelFromUrdf(str(robot.urdf_path))
    dirs = [str(p) for p in robot.package_dirs]
    geom = pin.buildGeomFromUrdf(full, str(robot.urdf_path), pin.GeometryType.COLLISION,
                                 package_dirs=dirs)
    if not geom.ngeoms:
        return robot.visual_model()
    if robot.locked_joints:
        ids = [full.getJointId(j) for j in robot.locked_joints]
        _, geom = pin.buildReducedModel(full, geom, ids, pin.neutral(full))
    return geom


def _extent(replay: Replay) -> float:
    points = np.vstack([replay.reference_path] + [s.path for s in replay.segments])
    return max(float(np.ptp(points, axis=0).max()), 0.5 * _reach(replay), 0.1)


def _reach(replay: Replay) -> float:
    """Distance from the base to the traced frame at the first pose [m] (arm size)."""
    q0 = replay.segments[0].q[0]
    return float(np.linalg.norm(replay.robot.frame_position(q0, replay.frame)))


def _draw_tube(node: meshcat.Visualizer, points: np.ndarray, radius: float,
               rgb: tuple[float, float, float], opacity: float = 1.0) -> None:
    vertices, faces = tube(points, radius)
    material = mg.MeshLambertMaterial(color=rgb_int(rgb), opacity=opacity)
    if len(faces):
        node.set_object(mg.TriangularMeshGeometry(vertices, faces), material)
    elif len(points):  # a trace that never moved: a dot where it stayed
        node.set_object(mg.Sphere(2 * radius), material)
        node.set_transform(_translation(np.asarray(points)[0]))


def _translation(p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def _style(vis: meshcat.Visualizer, replay: Replay, arm: _Arm) -> None:
    """Light background and a camera that frames the arm and every path."""
    vis["/Background"].set_property("top_color", list(BACKGROUND[0]))
    vis["/Background"].set_property("bottom_color", list(BACKGROUND[1]))
    vis["/Axes"].set_property("visible", False)
    poses = [s.q[k] for s in replay.segments for k in np.linspace(0, len(s.q) - 1, 5, dtype=int)]
    if replay.q_ref is not None:
        poses += [replay.q_ref[k] for k in np.linspace(0, len(replay.q_ref) - 1, 5, dtype=int)]
    paths = np.vstack([replay.reference_path, *[s.path for s in replay.segments]])
    points = np.vstack([paths, *[arm.outline(q) for q in poses]])
    view = frame_points(points, view_direction(paths, np.zeros(3)))
    # meshcat's orbit camera always looks at the world origin, so the scene (and the grid)
    # moves to put the view's target there.
    vis.set_transform(_translation(-view.target))
    vis["/Grid"].set_transform(_translation(-view.target))
    x, y, z = view.offset  # meshcat's camera frame is y-up: world (x, y, z) -> (x, z, -y)
    vis["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])


def _animate(vis: meshcat.Visualizer, replay: Replay, timeline: Timeline, arm: _Arm,
             ghost: _Arm | None, play: bool) -> None:
    first = replay.segments[0]
    arm.place(first.q[0])
    if ghost is not None and replay.q_ref is not None:
        ghost.place(replay.q_ref[0])
    anim = Animation(default_framerate=timeline.fps)
    for f, (i, k) in enumerate(zip(timeline.segment, timeline.sample)):
        with anim.at_frame(vis, f) as frame:
            for name, pose in zip(arm.names, arm.poses(replay.segments[i].q[k])):
                frame[name].set_transform(pose)
            if ghost is not None and replay.q_ref is not None:
                for name, pose in zip(ghost.names, ghost.poses(replay.q_ref[k])):
                    frame[name].set_transform(pose)
    vis.set_animation(anim, play=play, repetitions=1)


def message_count(commands: list[dict[str, Any]]) -> int:
    """How many messages the meshcat server sends a browser that connects after `commands`
    (it keeps one object and one transform per path, every property, one animation)."""
    object_and_properties: dict[str, int] = {}  # a new object drops the path's properties
    transforms, animations = set(), set()
    for c in commands:
        path = "/".join(p for p in c.get("path", "").split("/") if p)
        if c["type"] == "set_object":
            object_and_properties[path] = 1
        elif c["type"] == "set_property":
            object_and_properties[path] = object_and_properties.get(path, 0) + 1
        elif c["type"] == "set_transform":
            transforms.add(path)
        elif c["type"] == "set_animation":
            animations.add(path)
    return sum(object_and_properties.values()) + len(transforms) + len(animations)
