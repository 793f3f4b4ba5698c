"""The bounds of constrained norm-optimal ILC from its config section, and the check that
the reference itself respects them: a reference outside the position or velocity bounds is
a config error (no update could reach it within them); one whose inverse dynamics need more
input (or input rate) than the bounds allow is learned as well as the bounds let it, with a
warning that J cannot reach zero."""

from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np

from ilc_pin.config.sections import ConstraintsCfg
from ilc_pin.errors import ConfigError
from ilc_pin.learning.base import LearnerModel, robot_adds_gravity
from ilc_pin.learning.constrained_qp import Bounds
from ilc_pin.model.gains import vector
from ilc_pin.model.robot import Robot

log = logging.getLogger(__name__)


def _per_joint(value: float | list[float], nv: int, path: str) -> np.ndarray:
    return vector(value, nv, path) if isinstance(value, list) else np.full(nv, float(value))


def build_bounds(c: ConstraintsCfg, path: str, robot: Robot, nv: int) -> Bounds:
    """Bounds (constrained_qp.Bounds) of section `c` at config path `path`; robot: the
    URDF whose limits the defaults take."""
    lim = robot.limits
    effort = None
    if c.effort == "urdf":
        effort = c.effort_factor * lim.tau_max
    elif c.effort is not None:
        effort = _per_joint(c.effort, nv, f"{path}.effort")
    rate = None if c.rate is None else _per_joint(c.rate, nv, f"{path}.rate")
    for name, b, unit in (("effort", effort, "N m"), ("rate", rate, "N m/s")):
        if b is not None and np.any(b <= 0):
            j = int(np.argmin(b))
            raise ConfigError(
                f"'{path}.{name}': the bound of joint {robot.joint_names[j]} is {b[j]:g} "
                f"{unit}, which allows no {'input' if name == 'effort' else 'change of the input'}"
                f" at all, so no trial could follow the reference; give a positive bound in "
                f"{unit} (a Franka's torque rate limit is 1000 N m/s), or remove it")
    q_min = q_max = v_max = None
    if c.position_margin is not None:
        if not robot.euclidean:
            raise ConfigError(f"'{path}.position_margin': position bounds need revolute or "
                              f"prismatic joints; '{robot.name}' has continuous joints")
        q_min, q_max = lim.q_min + c.position_margin, lim.q_max - c.position_margin
        narrow = q_min >= q_max
        if narrow.any():
            j = int(np.argmax(narrow))
            raise ConfigError(f"'{path}.position_margin': {c.position_margin:g} rad leaves no "
                              f"range for joint {robot.joint_names[j]} (limits "
                              f"{lim.q_min[j]:g} .. {lim.q_max[j]:g} rad); use a smaller margin")
    if c.velocity_factor is not None:
        v_max = c.velocity_factor * lim.v_max
    return Bounds(effort, rate, q_min, q_max, v_max, c.feedforward_rate)


def added_torque(c: ConstraintsCfg, learner: LearnerModel,
                 robot: Robot) -> Callable[[np.ndarray], np.ndarray] | None:
    """With `effort: urdf` on a robot that adds its own gravity (`robot_adds_gravity`):
    q (K, nv) [rad] -> its gravity torque g(q_k) [N m], (K, nv), so that the effort bound
    is on the joint's torque, input plus gravity; None otherwise (the bound is on the
    input itself)."""
    if c.effort != "urdf" or not robot_adds_gravity(learner, robot):
        return None
    return robot.gravity


def check_reference(b: Bounds, path: str, learner: LearnerModel, r: np.ndarray,
                    names: list[str],
                    added: Callable[[np.ndarray], np.ndarray] | None = None) -> list[str]:
    """Check a joint-space reference r, shape (N+1, 2nv), against the bounds: ConfigError
    naming the field, the joint and the sample where its positions or velocities leave
    them; the notes (also logged as warnings) where the learner's inverse dynamics along
    it, the input it needs (torque inputs only), leave the effort or rate bound; added: the
    torque the robot adds (`added_torque`), counted in the effort bound's check."""
    nv, dt = learner.nv, learner.dt
    q, v = r[:, :nv], r[:, nv:2 * nv]
    hard = []
    if b.q_min is not None:
        hard.append(("position_margin", "position", q, b.q_min, b.q_max, "rad"))
    if b.v_max is not None:
        hard.append(("velocity_factor", "velocity", v, -b.v_max, b.v_max, "rad/s"))
    for field, what, x, lo, hi, unit in hard:
        found = _outside(x, lo, hi)
        if found is not None:
            k, j, bound = found
            raise ConfigError(
                f"'{path}.{field}': the reference itself leaves this bound: its {what} of "
                f"joint {names[j]} at sample {k} (t = {k * dt:.4g} s) is {x[k, j]:.6g} {unit}, "
                f"bound {bound:.6g} {unit}, so no update could track it within the bounds; "
                "loosen the bound or move, slow or shrink the reference")
    robot, notes = learner.robot, []
    if robot is None or learner.input_gain is not None or (b.effort is None and b.rate is None):
        return notes
    a = np.diff(v, axis=0) / dt
    tau = np.array([robot.M(q[k]) @ a[k] + robot.n(q[k], v[k]) for k in range(len(a))])
    joint = tau if added is None else tau + added(q[:-1])
    for field, x, bound, unit in (("effort", joint, b.effort, "N m"),
                                  ("rate", np.diff(tau, axis=0) / dt, b.rate, "N m/s")):
        found = None if bound is None else _outside(x, -bound, bound)
        if found is not None:
            k, j, lim = found
            notes.append(
                f"'{path}.{field}': the reference needs more than this bound allows (the "
                f"learner's inverse dynamics along it reach {x[k, j]:.6g} {unit} at joint "
                f"{names[j]}, sample {k}, bound {lim:.6g} {unit}): the updates stay within the "
                "bound and J cannot reach zero")
            log.warning("%s", notes[-1])
    return notes


def _outside(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[int, int, float] | None:
    """(sample, joint, bound) of the first sample of x, (K, nv), outside [lo, hi]."""
    bad = (x < lo) | (x > hi)
    if not bad.any():
        return None
    k, j = (int(i) for i in np.argwhere(bad)[0])
    return k, j, float(hi[j] if x[k, j] > hi[j] else lo[j])
