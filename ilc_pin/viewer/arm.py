"""The arm as the replay page draws it: its kinematic tree (the page does forward kinematics
itself, so a trial is sent as q(t) only) and its visual parts as small triangle meshes.

Each mesh file is read once (trimesh), split by material colour, decimated to a share of
FACE_BUDGET faces (quadric decimation, `fast-simplification`) and sent once, however many
parts use it; primitives (boxes, cylinders, spheres, capsules) are meshed here too.
Vertices are float32 [m], faces uint16 (uint32 for a part with more than 65535 vertices),
both base64.
"""

from __future__ import annotations

import base64
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ilc_pin.errors import IlcError
from ilc_pin.model.robot import Robot

log = logging.getLogger(__name__)

#: Faces of the whole drawn arm after decimation (UR5's meshes have 96k, Panda's 135k).
FACE_BUDGET = 30_000
#: A part keeps at least this many faces (or all it has).
MIN_PART_FACES = 300

_REVOLUTE = {"RX": (1, 0, 0), "RY": (0, 1, 0), "RZ": (0, 0, 1)}
_UNBOUNDED = {"RUBX": (1, 0, 0), "RUBY": (0, 1, 0), "RUBZ": (0, 0, 1)}
_PRISMATIC = {"PX": (1, 0, 0), "PY": (0, 1, 0), "PZ": (0, 0, 1)}


class ArmError(IlcError):
    """The page cannot draw this robot (a joint type its kinematics does not know)."""


def b64(array: np.ndarray, dtype: str) -> str:
    """array as little-endian `dtype` bytes, base64 (how the page receives arrays)."""
    return base64.b64encode(np.ascontiguousarray(array, dtype=np.dtype(dtype).newbyteorder("<"))
                            .tobytes()).decode("ascii")


def matrix(placement: pin.SE3) -> list[float]:
    """A placement as 16 numbers, column-major (three.js `Matrix4.fromArray`)."""
    return [float(x) for x in placement.homogeneous.T.ravel()]


def kinematics(robot: Robot) -> list[dict[str, Any]]:
    """Per joint 1..njoints-1: parent, placement in the parent joint, type ("R": revolute,
    "U": unbounded revolute (cos, sin), "P": prismatic), axis and first q index."""
    model = robot.model
    joints = []
    for j in range(1, model.njoints):
        kind, axis = _joint_kind(model.joints[j])
        joints.append({"parent": int(model.parents[j]), "placement": matrix(model.jointPlacements[j]),
                       "type": kind, "axis": axis, "iq": int(model.joints[j].idx_q)})
    return joints


def _joint_kind(joint: pin.JointModel) -> tuple[str, list[float]]:
    short = joint.shortname().removeprefix("JointModel")
    for kind, table in (("R", _REVOLUTE), ("U", _UNBOUNDED), ("P", _PRISMATIC)):
        if short in table:
            return kind, list(map(float, table[short]))
    unaligned = {"RevoluteUnaligned": "R", "RevoluteUnboundedUnaligned": "U",
                 "PrismaticUnaligned": "P"}
    if short in unaligned:
        return unaligned[short], [float(a) for a in joint.extract().axis]
    raise ArmError(f"the replay page cannot draw a {short} joint (it knows revolute, "
                   "continuous and prismatic joints); lock that joint in the config "
                   "(robot.locked_joints) to view this run")


@dataclass(frozen=True)
class Mesh:
    """One triangle mesh: vertices (V, 3) [m], faces (F, 3), colour RGBA in [0, 1]."""

    vertices: np.ndarray
    faces: np.ndarray
    rgba: tuple[float, float, float, float]

    def to_json(self) -> dict[str, Any]:
        small = len(self.vertices) <= 65535
        return {"vertices": b64(self.vertices, "f4"), "faces": b64(self.faces, "u2" if small else "u4"),
                "index": "u2" if small else "u4", "color": [round(c, 4) for c in self.rgba]}


def parts(robot: Robot, budget: int = FACE_BUDGET) -> dict[str, Any]:
    """The arm's visual parts: {"meshes": [...], "parts": [{joint, placement, scale,
    meshes: [ids]}], "faces": n, "corners": [(joint, (8, 3))]}; a mesh file used by several
    parts is sent once. The result is kept in the user's cache folder (`cache.cache_root()`,
    viewer/), keyed by the parts and their files' contents: reading and decimating UR5's
    Collada files takes seconds, a cached arm milliseconds."""
    geom = robot.visual_model()
    key = _cache_key(geom, budget)
    cached = _cached(key)
    if cached is not None:
        return cached
    drawn = _parts(geom, budget)
    _store(key, drawn)
    return drawn


def _parts(geom: pin.GeometryModel, budget: int) -> dict[str, Any]:
    loaded: dict[str, list[Mesh]] = {}
    objects = []
    for obj in geom.geometryObjects:
        key = _key(obj)
        if key not in loaded:
            loaded[key] = _load(obj)
        objects.append((obj, key))
    total = sum(len(m.faces) for ms in loaded.values() for m in ms)
    ratio = min(1.0, budget / max(total, 1))
    meshes: list[dict[str, Any]] = []
    ids: dict[str, list[int]] = {}
    for key, ms in loaded.items():
        ids[key] = []
        for m in ms:
            ids[key].append(len(meshes))
            meshes.append(_decimate(m, ratio).to_json())
    drawn, corners = [], []
    for obj, key in objects:
        if not ids[key]:
            continue
        drawn.append({"joint": int(obj.parentJoint), "placement": matrix(obj.placement),
                      "scale": [float(s) for s in obj.meshScale], "meshes": ids[key],
                      "name": obj.name})
        corners.append((int(obj.parentJoint), _corners(loaded[key], obj)))
    return {"meshes": meshes, "parts": drawn, "faces": sum(_faces(m) for m in meshes),
            "corners": corners}


def _corners(meshes: list[Mesh], obj: pin.GeometryObject) -> np.ndarray:
    """The 8 corners of a part's bounding box in its joint's frame, shape (8, 3) [m]."""
    v = np.vstack([m.vertices for m in meshes]) * np.asarray(obj.meshScale, float)
    lo, hi = v.min(axis=0), v.max(axis=0)
    box = np.array([[(lo, hi)[i >> k & 1][k] for k in range(3)] for i in range(8)])
    R, p = obj.placement.rotation, obj.placement.translation
    return box @ R.T + p


def outline(robot: Robot, corners: list[tuple[int, np.ndarray]], q: np.ndarray) -> np.ndarray:
    """World corners of every part's bounding box at configuration q, shape (8 P, 3) [m]."""
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q)
    out = [c @ data.oMi[j].rotation.T + data.oMi[j].translation for j, c in corners]
    return np.vstack(out) if out else np.zeros((0, 3))


CACHE_VERSION = "viewer-arm 1"


def _cache_key(geom: pin.GeometryModel, budget: int) -> str:
    import hashlib

    h = hashlib.sha256(f"{CACHE_VERSION} {budget} {MIN_PART_FACES}".encode())
    for obj in geom.geometryObjects:
        h.update(repr((obj.name, int(obj.parentJoint), matrix(obj.placement),
                       list(map(float, obj.meshScale)), list(map(float, obj.meshColor)),
                       _key(obj))).encode())
        if obj.meshPath and not _primitive(obj.geometry):
            try:
                h.update(Path(obj.meshPath).read_bytes())
            except OSError:
                h.update(b"unreadable")
    return h.hexdigest()[:32]


def _cache_file(key: str) -> Any:
    from ilc_pin.cache import cache_root

    return cache_root() / "viewer" / f"arm_{key}.json"


def _cached(key: str) -> dict[str, Any] | None:
    import json

    try:
        data = json.loads(_cache_file(key).read_text())
        data["corners"] = [(int(j), np.asarray(c, float)) for j, c in data["corners"]]
        return data  # type: ignore[no-any-return]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _store(key: str, drawn: dict[str, Any]) -> None:
    """Keep the arm in the cache; a cache that cannot be written is skipped, said once."""
    import json

    from ilc_pin.cache import cache_root
    from ilc_pin.errors import ResultsError
    from ilc_pin.safe_fs import write_bytes

    data = dict(drawn, corners=[(j, c.tolist()) for j, c in drawn["corners"]])
    path = _cache_file(key)
    try:
        write_bytes(path, json.dumps(data).encode(), root=cache_root(), fsync=False)
    except (OSError, ResultsError) as exc:
        log.info("cannot keep the decimated meshes in %s (%s)", path, exc)


def _faces(mesh: dict[str, Any]) -> int:
    return len(base64.b64decode(mesh["faces"])) // (6 if mesh["index"] == "u2" else 12)


def _key(obj: pin.GeometryObject) -> str:
    """Same file (or same primitive) -> same key; the mesh is sent once."""
    g = obj.geometry
    color = tuple(np.round(obj.meshColor, 3))
    if isinstance(g, pin.hppfcl.BVHModelBase) or obj.meshPath and not _primitive(g):
        return f"file:{obj.meshPath}:{color}"
    return f"{type(g).__name__}:{_primitive_size(g)}:{color}"


def _primitive(g: Any) -> bool:
    fcl = pin.hppfcl
    return isinstance(g, (fcl.Box, fcl.Cylinder, fcl.Sphere, fcl.Capsule, fcl.Cone))


def _primitive_size(g: Any) -> tuple[float, ...]:
    fcl = pin.hppfcl
    if isinstance(g, fcl.Box):
        return tuple(map(float, 2 * np.asarray(g.halfSide)))
    if isinstance(g, fcl.Sphere):
        return (float(g.radius),)
    return (float(g.radius), float(2 * g.halfLength))


def _load(obj: pin.GeometryObject) -> list[Mesh]:
    """A part's meshes, one per material colour; [] (with a warning) if it cannot be read."""
    import trimesh

    g = obj.geometry
    rgba = tuple(float(c) for c in obj.meshColor)
    fcl = pin.hppfcl
    if _primitive(g):
        size = _primitive_size(g)
        if isinstance(g, fcl.Box):
            tm = trimesh.creation.box(extents=size)
        elif isinstance(g, fcl.Sphere):
            tm = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
        elif isinstance(g, fcl.Capsule):
            tm = trimesh.creation.capsule(height=size[1], radius=size[0], count=[16, 8])
        elif isinstance(g, fcl.Cone):
            tm = trimesh.creation.cone(radius=size[0], height=size[1], sections=24)
            tm.apply_translation([0, 0, -size[1] / 2])
        else:
            tm = trimesh.creation.cylinder(radius=size[0], height=size[1], sections=24)
        return [Mesh(np.asarray(tm.vertices), np.asarray(tm.faces), rgba)]  # type: ignore[arg-type]
    try:
        loaded = trimesh.load(str(obj.meshPath))
    except Exception as exc:  # noqa: BLE001 (any reader error: draw the arm without it)
        log.warning("cannot read mesh %s (%s); the page draws the arm without it",
                    obj.meshPath, exc)
        return []
    pieces = loaded.dump() if isinstance(loaded, trimesh.Scene) else [loaded]
    by_color: dict[tuple[float, ...], list[Any]] = {}
    for piece in pieces:
        if not hasattr(piece, "faces") or not len(piece.faces):
            continue
        by_color.setdefault(_color(piece, rgba), []).append(piece)
    out = []
    for color, group in by_color.items():
        merged = trimesh.util.concatenate(group) if len(group) > 1 else group[0]
        merged.merge_vertices()
        out.append(Mesh(np.asarray(merged.vertices), np.asarray(merged.faces), color))  # type: ignore[arg-type]
    return out


def _color(piece: Any, default: tuple[float, ...]) -> tuple[float, ...]:
    """The piece's material colour (Collada files carry their own), else the URDF's."""
    try:
        c = np.asarray(piece.visual.material.main_color, float) / 255.0
    except AttributeError:
        try:
            c = np.asarray(piece.visual.face_colors, float).mean(axis=0) / 255.0
        except Exception:  # noqa: BLE001 (no visual information at all)
            return tuple(default)
    return tuple(round(float(x), 3) for x in c[:4])


def _decimate(mesh: Mesh, ratio: float) -> Mesh:
    """The mesh with about `ratio` of its faces (never fewer than MIN_PART_FACES)."""
    n = len(mesh.faces)
    target = max(int(n * ratio), MIN_PART_FACES)
    if target >= n:
        return mesh
    import fast_simplification

    points, faces = fast_simplification.simplify(mesh.vertices.astype(np.float32),
                                                 mesh.faces.astype(np.int32),
                                                 target_reduction=1.0 - target / n)
    return Mesh(np.asarray(points), np.asarray(faces), mesh.rgba)
