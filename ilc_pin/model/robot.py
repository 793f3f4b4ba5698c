"""Robot models: a URDF path or a registry name -> a validated, immutable Pinocchio model.

This is the only module (with `kinematics` helpers below) that speaks Pinocchio's camelCase
API. Everything above it uses the paper's notation: M(q), n(q, v), J(q), J_dot(q, v).

    M(q) v_dot + n(q, v) = tau,    n(q, v) = C(q, v) v + F v + g(q)        (paper eq. 1)

F is the URDF joint damping (`<dynamics damping=...>`), which Pinocchio stores in
`model.damping` but does not apply in RNEA/ABA: it is added here explicitly.
"""

from __future__ import annotations

import hashlib
import logging
import os
from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pinocchio as pin

from ilc_pin.cache import cache_root, installed_version, marked, touch
from ilc_pin.errors import RobotError
from ilc_pin.model.registry import (data_package_share, entry, entry_path, gripper_joints,
                                    in_data_package,
                                    is_known_name, unknown_name_message)

log = logging.getLogger(__name__)

example_robot_data_share = data_package_share  # the share folder of example-robot-data


@dataclass(frozen=True)
class JointLimits:
    """Joint limits from the URDF, each shape (nv,) (one per joint angle): [rad], [rad/s],
    [N m] (or m, m/s, N)."""

    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    tau_max: np.ndarray


@dataclass(frozen=True)
class InertiaOverride:
    """Change one link's inertial parameters: `scale` multiplies mass and rotational inertia
    (density change, centre of mass kept); `mass` sets the mass the same way (scale = mass/m)."""

    link: str
    scale: float | None = None
    mass: float | None = None


@dataclass(frozen=True)
class Payload:
    """A point mass [kg] rigidly attached to `frame` at `offset` [m] in that frame."""

    frame: str
    mass: float
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


def resolve_urdf(source: str | Path, base_dir: Path | None = None
                 ) -> tuple[Path, list[Path], tuple[str, ...], tuple[str, ...]]:
    """Map a robot name or URDF path to (urdf path, package dirs, default locked joints,
    default active joints). A relative path is tried against base_dir, then the current
    folder, then example-robot-data's `robots/` folder."""
    text = str(source)
    e = entry(text)
    if e is not None:
        try:
            path, dirs = entry_path(e)
        except RobotError as exc:
            raise RobotError(f"robot '{text}': {exc}") from None
        return path, dirs, e.locked_joints, e.active_joints
    if "\x00" in text or len(text) > 4096:
        raise RobotError(f"robot source {text[:60]!r}... is not a name or a path (it "
                         f"{'contains a NUL character' if chr(0) in text else 'is too long'}); "
                         "give a robot name or a URDF path")
    try:
        return _resolve_path(text, base_dir)
    except OSError as exc:  # e.g. a file name component longer than 255 bytes
        raise RobotError(f"cannot use robot source {text[:80]!r}: {exc.strerror or exc}; "
                         "give a robot name or a URDF path") from None


def _resolve_path(text: str, base_dir: Path | None
                  ) -> tuple[Path, list[Path], tuple[str, ...], tuple[str, ...]]:
    path = Path(text).expanduser()
    if not path.is_absolute() and base_dir is not None and not path.exists():
        path = base_dir / path
    if not path.exists() and not Path(text).is_absolute():
        packaged = in_data_package(text)
        if packaged is not None:
            return packaged, package_dirs_for(packaged), (), ()
    if path.suffix.lower() != ".urdf" and not path.exists():
        raise RobotError(unknown_name_message(text))
    if not path.is_file():
        raise RobotError(f"URDF file not found: {path}; check the path. "
                         + unknown_name_message(text).split("; ", 1)[1])
    return path.resolve(), package_dirs_for(path.resolve()), (), ()


def package_dirs_for(urdf: Path) -> list[Path]:
    """Where `package://NAME/...` mesh URIs of a URDF file may resolve: the folders above
    the file (NAME is often one of them), $ROS_PACKAGE_PATH, and example-robot-data."""
    dirs = list(urdf.parents)
    dirs += [Path(p) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
    try:
        dirs.append(example_robot_data_share())
    except RobotError:
        pass
    return dirs


#: The code of the URDF check: urdf_check.py, and `check_urdf` below.
_CHECKER = Path(__file__).with_name("urdf_check.py")


@lru_cache(maxsize=1)
def checker_digest() -> str:
    """SHA-256 (hex) of the URDF check's own code: urdf_check.py and `check_urdf`, so a stamp
    written by a check that has since changed (what it accepts) never counts."""
    import inspect

    h = hashlib.sha256(_CHECKER.read_bytes())
    h.update(inspect.getsource(check_urdf).encode())
    return h.hexdigest()


@lru_cache(maxsize=1)
def _checker_version() -> str:
    """yourdfpy's installed version (read once: it lists the site-packages folder)."""
    return installed_version("yourdfpy") or "none"


def urdf_stamp(path: Path) -> Path:
    """Where a passed check of this URDF's exact content is remembered: a hash of the bytes,
    the check's own code (`checker_digest`) and yourdfpy's version
    (cache_root()/urdf-valid/<sha256>)."""
    h = hashlib.sha256(path.read_bytes())
    h.update(f"\0check {checker_digest()}\0yourdfpy {_checker_version()}".encode())
    return cache_root() / "urdf-valid" / h.hexdigest()


def validate_urdf(path: Path) -> None:
    """`check_urdf`, done once per URDF content: a pass is remembered in the cache (importing
    yourdfpy costs half a second), a failure is checked again every time."""
    try:
        stamp = urdf_stamp(path)
    except OSError as exc:
        raise RobotError(f"cannot read URDF {path}: {exc}") from exc
    if marked(stamp):
        return
    check_urdf(path)
    if not touch(stamp):
        log.debug("URDF check of %s not cached: %s is not writable", path, stamp.parent)


def check_urdf(path: Path) -> None:
    """Check tree and physics (`urdf_check`), then parse with yourdfpy (independently of
    Pinocchio); raise `RobotError` naming the problem when the file is not well-formed XML,
    not a valid URDF or not a physically valid model."""
    import yourdfpy

    from ilc_pin.model.urdf_check import check_urdf_file

    check_urdf_file(path)  # yourdfpy falls back silently on broken XML: check it first
    quiet = logging.getLogger("yourdfpy")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)
    try:
        urdf = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False)
    except Exception as exc:  # yourdfpy raises many types for invalid files
        raise RobotError(f"invalid URDF {path}: {exc}") from exc
    finally:
        quiet.setLevel(level)
    if not urdf.validate():
        problems = "; ".join(str(e) for e in urdf._errors) or "unknown problem"
        raise RobotError(f"invalid URDF {path}: {problems}")
    if not urdf.robot.joints or not urdf.actuated_joints:
        raise RobotError(f"URDF {path} has no actuated joints; an arm needs at least one")


def _floats(text: str | None, n: int) -> np.ndarray:
    values = np.array([float(x) for x in (text or "").split()] or [0.0] * n)
    if values.shape != (n,):
        raise ValueError(f"expected {n} numbers, got '{text}'")
    return values


def link_inertias(path: Path) -> dict[str, tuple[float, pin.Inertia]]:
    """(mass [kg], inertia in the link frame) of every URDF link with an <inertial>, read
    with the standard library (yourdfpy costs half a second to import): origin xyz and rpy
    (URDF convention R = Rz(yaw) Ry(pitch) Rx(roll)), mass, inertia; missing values are 0."""
    import xml.etree.ElementTree as ET

    out: dict[str, tuple[float, pin.Inertia]] = {}
    for link in ET.parse(path).getroot().iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        origin, mass, tensor = (inertial.find(t) for t in ("origin", "mass", "inertia"))
        xyz = _floats(None if origin is None else origin.get("xyz"), 3)
        rot = pin.rpy.rpyToMatrix(*_floats(None if origin is None else origin.get("rpy"), 3))
        m = float(mass.get("value", 0.0)) if mass is not None else 0.0
        get = (lambda k: 0.0) if tensor is None else (lambda k: float(tensor.get(k, 0.0)))
        I = np.array([[get("ixx"), get("ixy"), get("ixz")], [get("ixy"), get("iyy"), get("iyz")],
                      [get("ixz"), get("iyz"), get("izz")]])
        out[link.get("name", "")] = (m, pin.Inertia(m, xyz, rot @ I @ rot.T))
    return out


def _add_inertia(model: pin.Model, frame_name: str, inertia: pin.Inertia, factor: float,
                 field: str | None = None) -> None:
    """Add `factor * inertia` (given in frame `frame_name`) to the joint that carries it;
    field: the config field to name in an error."""
    frame = model.frames[model.getFrameId(frame_name)]
    in_joint = frame.placement.act(inertia)
    from ilc_pin.model.urdf_check import MAX_INERTIA, MAX_MASS

    params = model.inertias[frame.parentJoint].toDynamicParameters()
    with np.errstate(all="ignore"):  # an overflow is refused below, not warned about
        params = params + factor * in_joint.toDynamicParameters()
    if params[0] <= 0.0:
        raise RobotError(f"inertia change on '{frame_name}' leaves a non-positive mass", field)
    # the bounds of the URDF check (urdf_check.MAX_*): a scale or payload of 1e308 would
    # overflow M(q) later; the joint's inertia (parameters 4-9, about its origin) likewise
    if not (np.isfinite(params).all() and params[0] <= MAX_MASS
            and (np.abs(params[4:]) <= MAX_INERTIA).all()):
        raise RobotError(f"inertia change on '{frame_name}' gives the body a mass of "
                         f"{params[0]:.3g} kg (at most {MAX_MASS:g}) or inertia entries "
                         f"beyond {MAX_INERTIA:g} kg m^2; no robot link has that: fix the "
                         "scale, mass or payload", field)
    model.inertias[frame.parentJoint] = pin.Inertia.FromDynamicParameters(params)


class Robot:
    """An immutable robot model with the dynamics and kinematics the learner needs.

    Build it with `load_robot`. `model` is never changed after construction; a plant that
    differs from the learner's model is a separate `Robot`.
    """

    def __init__(self, name: str, urdf_path: Path, package_dirs: Sequence[Path],
                 model: pin.Model, locked_joints: tuple[str, ...] = ()) -> None:
        self.name = name
        self.urdf_path = urdf_path
        self.package_dirs = list(package_dirs)
        self.model = model
        self.locked_joints = locked_joints
        self.data = model.createData()

    # ---- sizes and names -------------------------------------------------------------
    @property
    def nq(self) -> int:
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        return int(self.model.nv)

    @property
    def joint_names(self) -> list[str]:
        """Names of the (unlocked) joints, in the order of q."""
        return list(self.model.names)[1:]

    @property
    def frame_names(self) -> list[str]:
        return [f.name for f in self.model.frames]

    @property
    def damping(self) -> np.ndarray:
        """Viscous friction coefficients F (diagonal), shape (nv,) [N m s/rad]."""
        return np.asarray(self.model.damping, dtype=float).copy()

    @cached_property
    def limits(self) -> JointLimits:
        """Limits per joint angle (nv values): a continuous joint has q_min = -inf,
        q_max = +inf (Pinocchio's nq-sized position limits hold its cos/sin bounds)."""
        m = self.model
        q_min, q_max = np.full(self.nv, -np.inf), np.full(self.nv, np.inf)
        for j in m.joints[1:]:
            if j.nq == j.nv:
                q_min[j.idx_v:j.idx_v + j.nv] = m.lowerPositionLimit[j.idx_q:j.idx_q + j.nq]
                q_max[j.idx_v:j.idx_v + j.nv] = m.upperPositionLimit[j.idx_q:j.idx_q + j.nq]
        return JointLimits(
            q_min=q_min, q_max=q_max,
            v_max=np.asarray(m.velocityLimit, float).copy(),
            tau_max=np.asarray(m.effortLimit, float).copy(),
        )

    # ---- joint angles (nv values) and configurations (nq values) -----------------------
    @property
    def euclidean(self) -> bool:
        """True when q is the vector of joint angles (revolute and prismatic joints only);
        False with continuous joints, whose configuration is (cos, sin) (nq > nv)."""
        return self.nq == self.nv

    def configuration(self, theta: np.ndarray) -> np.ndarray:
        """q (nq,) from joint angles theta (nv,) [rad or m]: q = integrate(neutral, theta);
        q = theta when `euclidean`. Also for a stack (K, nv) -> (K, nq)."""
        theta = np.asarray(theta, float)
        if self.euclidean:
            return theta.copy()
        if theta.ndim == 2:
            return np.array([self.configuration(t) for t in theta])
        return np.asarray(pin.integrate(self.model, pin.neutral(self.model), theta), float)

    def angles(self, q: np.ndarray, around: np.ndarray | None = None) -> np.ndarray:
        """Joint angles (nv,) of a configuration q (nq,): theta = around + difference(
        configuration(around), q), continuous angles taken within pi of `around` (default
        0); theta = q when `euclidean`. Also for a stack (K, nq) -> (K, nv)."""
        q = np.asarray(q, float)
        if self.euclidean:
            return q.copy()
        base = np.zeros(self.nv) if around is None else np.asarray(around, float)
        q_base = self.configuration(base)
        diff = pin.difference
        if q.ndim == 2:
            return base + np.array([diff(self.model, q_base, qk) for qk in q])
        return base + diff(self.model, q_base, q)

    def integrate(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """q (+) dq for stacks (K, nq), (K, nv) -> (K, nq): q + dq when `euclidean`."""
        if self.euclidean:
            return q + dq
        return np.array([pin.integrate(self.model, qk, dk) for qk, dk in zip(q, dq)])

    def frame_id(self, frame: str, field: str | None = None) -> int:
        """Index of a frame (a link's frame when a joint shares its name); `RobotError`
        listing the frames if it does not exist, naming the config `field` if given."""
        if not self.model.existFrame(frame):
            where = f"'{field}': " if field else ""
            raise RobotError(
                f"{where}frame '{frame}' not in robot '{self.name}'; frames: "
                f"{', '.join(self.frame_names)}")
        ids = [i for i, f in enumerate(self.model.frames) if f.name == frame]
        body = [i for i in ids if self.model.frames[i].type == pin.FrameType.BODY]
        return (body or ids)[0]

    def tip_frame(self) -> str:
        """The tip of the moving chain: of the frames carried by the deepest joint, the
        link frame farthest from it (a tool flange, a foot): a default traced frame."""
        model = self.model
        if model.njoints < 2:
            return self.frame_names[-1]
        depth = [0] * model.njoints
        for j in range(1, model.njoints):
            depth[j] = depth[model.parents[j]] + 1
        deepest = max(range(1, model.njoints), key=lambda j: depth[j])
        frames = [i for i, f in enumerate(model.frames) if f.parentJoint == deepest]
        pin.framesForwardKinematics(model, self.data, self.neutral())
        origin = self.data.oMi[deepest].translation
        def key(i: int) -> tuple[float, bool]:  # a link rather than the joint at its origin
            far = float(np.linalg.norm(self.data.oMf[i].translation - origin))
            return round(far, 9), model.frames[i].type == pin.FrameType.BODY
        return model.frames[max(frames, key=key)].name

    def neutral(self) -> np.ndarray:
        return np.asarray(pin.neutral(self.model), float)

    # ---- dynamics (paper eq. 1) ------------------------------------------------------
    def M(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia matrix M(q) by CRBA, shape (nv, nv) [kg m^2]."""
        mass = pin.crba(self.model, self.data, q)
        return np.triu(mass) + np.triu(mass, 1).T

    def n(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """n(q, v) = C(q, v) v + F v + g(q) by RNEA plus URDF damping, shape (nv,) [N m]."""
        zero = np.zeros(self.nv)
        return pin.rnea(self.model, self.data, q, v, zero) + self.model.damping * v

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """The gravity torque g(q_k) at every row of q (K, nq), shape (K, nv) [N m]."""
        return np.array([pin.computeGeneralizedGravity(self.model, self.data, qk) for qk in q])

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """v_dot = M^-1 (tau - n(q, v)) by ABA with friction, shape (nv,) [rad/s^2]."""
        return pin.aba(self.model, self.data, q, v, tau - self.model.damping * v)

    def forward_dynamics_derivatives(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray
                                     ) -> tuple[np.ndarray, ...]:
        """v_dot = ABA(q, v, tau - F v) at K points (time-major, each (K, nv)) and its
        analytical Jacobians: returns v_dot (K, nv) and d v_dot / dq, / dv, / dtau
        (each (K, nv, nv)); d/dtau = M^-1, and d/dv includes the friction term -M^-1 F."""
        K, nv = len(q), self.nv
        a, a_q = np.empty((K, nv)), np.empty((K, nv, nv))
        a_v, a_tau = np.empty((K, nv, nv)), np.empty((K, nv, nv))
        model, data, F = self.model, self.data, self.model.damping
        tau_net = tau - F * v
        derivatives = pin.computeABADerivatives
        for k in range(K):  # one call per point: Pinocchio has no batched derivatives
            a_q[k], a_v[k], a_tau[k] = derivatives(model, data, q[k], v[k], tau_net[k])
            a[k] = data.ddq
        a_v -= a_tau * F
        return a, a_q, a_v, a_tau

    # ---- kinematics ------------------------------------------------------------------
    def frame_position(self, q: np.ndarray, frame: str) -> np.ndarray:
        """World position of `frame`, shape (3,) [m]."""
        fid = self.frame_id(frame)
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[fid].translation.copy()

    def jacobian(self, q: np.ndarray, frame: str) -> np.ndarray:
        """Frame Jacobian, world-aligned at the frame origin, shape (6, nv): rows [v; omega]."""
        fid = self.frame_id(frame)
        return pin.computeFrameJacobian(self.model, self.data, q, fid, pin.LOCAL_WORLD_ALIGNED)

    def jacobian_dot(self, q: np.ndarray, v: np.ndarray, frame: str) -> np.ndarray:
        """Time derivative of `jacobian` along velocity v, shape (6, nv)."""
        fid = self.frame_id(frame)
        pin.computeJointJacobiansTimeVariation(self.model, self.data, q, v)
        pin.updateFramePlacements(self.model, self.data)
        return pin.getFrameJacobianTimeVariation(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED)

    def visual_model(self) -> pin.GeometryModel:
        """Visual geometry (meshes or primitives) for this model, locked joints removed."""
        full = pin.buildModelFromUrdf(str(self.urdf_path))
        geom = _visual_geometry(full, self.urdf_path, self.package_dirs)
        if self.locked_joints:
            _, geom = reduced_model(full, self.locked_joints, geom)
        return geom


def _visual_geometry(model: pin.Model, urdf: Path, package_dirs: Sequence[Path]
                     ) -> pin.GeometryModel:
    """The URDF's visual geometry; meshes that cannot be loaded are left out, each named in
    a warning (the arm is drawn without them)."""
    import shutil

    from ilc_pin.model.meshes import without_meshes, without_missing_meshes
    from ilc_pin.model.urdf_check import native_stderr

    def build(path: Path) -> pin.GeometryModel:
        with native_stderr():
            return pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.VISUAL,
                                         package_dirs=[str(p) for p in package_dirs])

    try:
        return build(urdf)
    except ValueError as exc:
        first = exc
    cleaned, dropped = without_missing_meshes(urdf, package_dirs)
    if dropped:
        log.warning("%s: cannot load mesh %s; drawing the robot without %s", urdf,
                    ", ".join(dropped), "it" if len(dropped) == 1 else "them")
    try:
        return build(cleaned)
    except ValueError as exc:
        log.warning("%s: cannot load its meshes (%s; first: %s); drawing only its "
                    "primitive shapes", urdf, exc, first)
        bare = without_meshes(urdf)
        try:
            return build(bare)
        finally:
            shutil.rmtree(bare.parent, ignore_errors=True)
    finally:
        shutil.rmtree(cleaned.parent, ignore_errors=True)


#: Models built from URDFs in this process, by path and check stamp (the content's hash
#: in the cache folder): a run loads the same URDF for the budget, the learner and the
#: plant; each gets a copy (`urdf_model`).
_BUILT: dict[tuple[str, Path], pin.Model] = {}
_BUILT_MAX = 8


def urdf_model(urdf_path: Path) -> pin.Model:
    """A new `pin.Model` of the URDF at urdf_path (its own copy): checked (`validate_urdf`)
    and built by Pinocchio once per path and content in a process."""
    try:
        key = (str(urdf_path), urdf_stamp(urdf_path))
    except OSError as exc:
        raise RobotError(f"cannot read URDF {urdf_path}: {exc}") from exc
    built = _BUILT.get(key)
    if built is None:
        validate_urdf(urdf_path)
        built = _build(urdf_path)
        while len(_BUILT) >= _BUILT_MAX:
            del _BUILT[next(iter(_BUILT))]
        _BUILT[key] = built
    return pin.Model(built)


def _build(urdf_path: Path) -> pin.Model:
    from ilc_pin.model.urdf_check import native_stderr

    try:
        with native_stderr() as said:  # urdfdom prints on fd 2; say it in the error instead
            model = pin.buildModelFromUrdf(str(urdf_path))
    except Exception as exc:
        detail = f" (urdfdom: {' '.join(said[0].split())[:500]})" if said and said[0] else ""
        raise RobotError(f"Pinocchio cannot build a model from {urdf_path}: {exc}{detail}; "
                         "check the file against the URDF format") from exc
    if said and said[0]:
        log.debug("urdfdom on %s: %s", urdf_path, said[0])
    return model


def load_robot(
    source: str | Path,
    *,
    base_dir: Path | None = None,
    gravity: Sequence[float] | None = (0.0, 0.0, -9.81),
    locked_joints: Sequence[str] | None = None,
    inertia_overrides: Sequence[InertiaOverride] = (),
    payloads: Sequence[Payload] = (),
    damping: Mapping[str, float] | None = None,
    active_joints: Sequence[str] | None = None,
) -> Robot:
    """Load a robot by name (`known_robot_names()`) or URDF path.

    The URDF is validated by yourdfpy first, so a malformed file gives a clear `RobotError`.
    `gravity` is the world gravity vector [m/s^2] (None or zeros: no gravity).
    `locked_joints` default to the registry entry's (Panda: the fingers); `active_joints`
    (or the entry's) instead locks every joint not listed: a leg or an arm cut from a
    floating-base robot, whose URDF root is fixed to the world.
    `damping` replaces the URDF viscous friction of named joints [N m s/rad].
    """
    urdf_path, package_dirs, default_locked, default_active = resolve_urdf(source, base_dir)
    model = urdf_model(urdf_path)
    locked = _locked(model, str(source), locked_joints, active_joints, default_locked,
                     default_active)
    if locked:
        model = reduced_model(model, locked)
    model.gravity.linear[:] = np.zeros(3) if gravity is None else np.asarray(gravity, float)
    robot_name = str(source) if is_known_name(str(source)) else urdf_path.stem
    robot = Robot(robot_name, urdf_path, package_dirs, model, locked)
    _apply_changes(robot, inertia_overrides, payloads, damping or {})
    robot.data = model.createData()
    return robot


_RENAMED = "\x00"  # marks frames renamed while a model is reduced


def reduced_model(model: pin.Model, locked: Sequence[str], geom: pin.GeometryModel | None = None
                  ) -> Any:
    """`pin.buildReducedModel` with joints `locked` at the neutral configuration.

    Pinocchio looks joint frames up by name alone and fails when a link (or any other
    frame) shares a joint's name; such frames are renamed for the reduction and
    their names restored after, so the joint frame is the one selected."""
    work = pin.Model(model)
    joints = set(list(work.names)[1:])
    for i, frame in enumerate(work.frames):
        if frame.name in joints and frame.type != pin.FrameType.JOINT:
            frame.name = f"{frame.name}{_RENAMED}{i}"
            work.frames[i] = frame
    ids = [work.getJointId(j) for j in locked]
    q = pin.neutral(work)
    out = (pin.buildReducedModel(work, ids, q) if geom is None
           else pin.buildReducedModel(work, geom, ids, q))
    reduced = out if geom is None else out[0]
    for i, frame in enumerate(reduced.frames):
        if _RENAMED in frame.name:
            frame.name = frame.name.split(_RENAMED)[0]
            reduced.frames[i] = frame
    return out


def _locked(model: pin.Model, source: str, locked: Sequence[str] | None,
            active: Sequence[str] | None, default_locked: tuple[str, ...],
            default_active: tuple[str, ...]) -> tuple[str, ...]:
    """The joints to lock: given locked_joints, else all but the given active_joints,
    else the registry's defaults, else a registry robot's gripper joints (in that order)."""
    if locked is not None and active is not None:
        raise RobotError("give either locked_joints or active_joints, not both",
                         "active_joints")
    joints = list(model.names)[1:]
    for field, names in (("locked_joints", locked), ("active_joints", active)):
        unknown = [j for j in names or () if j not in joints]
        if unknown:
            raise RobotError(f"{field}: {unknown} not joints of '{source}'; joints: "
                             f"{', '.join(joints)}", field)
    if locked is not None:
        return tuple(locked)
    keep = active if active is not None else (default_active or None)
    if keep is not None:
        if not keep:
            raise RobotError("active_joints is empty: keep at least one joint", "active_joints")
        return tuple(j for j in joints if j not in keep)
    return tuple(default_locked) or gripper_joints(source, joints)


def _apply_changes(robot: Robot, overrides: Sequence[InertiaOverride],
                   payloads: Sequence[Payload], damping: Mapping[str, float]) -> None:
    """Apply inertial overrides, payloads and damping changes while the model is built."""
    from ilc_pin.model.urdf_check import MAX_FRICTION, MAX_LENGTH

    model = robot.model
    if overrides:
        try:
            inertias = link_inertias(robot.urdf_path)
        except ValueError as exc:
            raise RobotError(f"cannot read the inertials of {robot.urdf_path}: {exc}") from exc
        for i, o in enumerate(overrides):
            if o.link not in inertias:
                raise RobotError(f"inertia override: link '{o.link}' has no inertial in "
                                 f"'{robot.name}'; links with inertia: {', '.join(inertias)}",
                                 f"inertia[{i}].link")
            mass, inertia = inertias[o.link]
            scale = o.scale if o.scale is not None else (o.mass or 0.0) / mass
            _add_inertia(model, o.link, inertia, scale - 1.0,
                         f"inertia[{i}].{'scale' if o.scale is not None else 'mass'}")
    for i, p in enumerate(payloads):
        if not all(abs(x) <= MAX_LENGTH for x in p.offset):
            raise RobotError(f"payload offset {tuple(p.offset)} is beyond {MAX_LENGTH:g} m of "
                             "its frame; give the offset in metres", f"payloads[{i}].offset")
        if not model.existFrame(p.frame):
            raise RobotError(f"payload frame '{p.frame}' not in robot '{robot.name}'; "
                             f"frames: {', '.join(robot.frame_names)}", f"payloads[{i}].frame")
        _add_inertia(model, p.frame, pin.Inertia(p.mass, np.asarray(p.offset, float),
                                                 np.eye(3) * 1e-9), 1.0, f"payloads[{i}].mass")
    for joint, value in damping.items():
        if not model.existJointName(joint):
            raise RobotError(f"damping: joint '{joint}' not in '{robot.name}'; joints: "
                             f"{', '.join(robot.joint_names)}", f"damping.{joint}")
        if not 0.0 <= value <= MAX_FRICTION:  # finite: it sets how stiff the plant is
            raise RobotError(f"damping of joint '{joint}' is {value:g} N m s/rad; it must be "
                             f"between 0 and {MAX_FRICTION:g} (the bound of the URDF check, "
                             "far above any real joint's viscous friction)",
                             f"damping.{joint}")
        model.damping[model.joints[model.getJointId(joint)].idx_v] = value
