"""Where a template's task goes on a robot: a reference defined relative to the robot.

`reference.type: robot_circle` (configs/templates/) places the paper's circle (17) so that
the same config fits any arm:

* joint space: the start posture is the middle of every joint's range (0 for a
  continuous joint); the circle runs in the two joints that carry the most inertia
  there (largest M_jj), centred in their ranges, radius = fraction x the smaller of the
  two ranges (a range counts at most 2 pi).
* task space: the tool frame (`output.frame: auto`: the registry's tool, else the tip of
  the moving chain) tracks the world axes it can move along (`output.axes: auto`: the
  rows of its position Jacobian that are not zero, x y z for a spatial arm); the start
  posture is the most manipulable (largest sqrt(det(J J^T))) of 64 seeded postures inside
  the middle half of the joint ranges; the circle lies in the first two tracked axes
  (horizontal for a spatial arm), radius = fraction x the arm's reach.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ilc_pin.model.robot import Robot

CANDIDATES = 64
SEED = 0
MAX_RANGE = 2 * np.pi


@dataclass(frozen=True)
class Placement:
    """theta0: start joint angles (nv,); amplitude [rad or m]; axes: the circle's two
    output coordinates."""

    theta0: np.ndarray
    amplitude: float
    axes: tuple[int, int]


def ranges(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """(centre, span) of every joint's range, span capped at 2 pi (continuous: 0, 2 pi)."""
    lo, hi = robot.limits.q_min, robot.limits.q_max
    finite = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
    lo, hi = np.where(finite, lo, 0.0), np.where(finite, hi, 0.0)
    centre = 0.5 * (lo + hi)
    span = np.where(finite, np.minimum(hi - lo, MAX_RANGE), MAX_RANGE)
    return centre, span


def joint_circle(robot: Robot, fraction: float) -> Placement:
    """The joint-space circle of the module docstring."""
    centre, span = ranges(robot)
    if robot.nv < 2:
        raise ValueError("a joint-space circle needs two joints")
    M = np.diag(robot.M(robot.configuration(centre)))
    i, j = sorted(int(k) for k in np.argsort(-M, kind="stable")[:2])
    a = fraction * float(min(span[i], span[j]))
    theta0 = centre.copy()
    theta0[i] -= a  # the circle spans [start, start + 2a] on axis i
    return Placement(theta0, a, (i, j))


def movable_axes(robot: Robot, frame: str, tol: float = 1e-6) -> list[int]:
    """World axes (0, 1, 2 = x, y, z) along which `frame` moves (at any of the seeded
    postures: a stretched arm alone may hide one)."""
    J = np.array([robot.jacobian(robot.configuration(p), frame)[:3]
                  for p in postures(robot)[:8]])
    norms = np.linalg.norm(J, axis=(0, 2))
    return [k for k in range(3) if norms[k] > tol * max(norms.max(), 1e-300)]


def postures(robot: Robot) -> list[np.ndarray]:
    """Mid-range, then seeded postures inside the middle half of the joint ranges."""
    centre, span = ranges(robot)
    rng = np.random.default_rng(SEED)
    return [centre] + [centre + span * rng.uniform(-0.25, 0.25, robot.nv)
                       for _ in range(CANDIDATES - 1)]


def task_starts(robot: Robot, frame: str, axes: list[int]) -> list[np.ndarray]:
    """The `CANDIDATES` seeded postures (middle half of the ranges), most manipulable
    first (stable order for equal values)."""
    def w(theta: np.ndarray) -> float:
        J = robot.jacobian(robot.configuration(theta), frame)[axes]
        return float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))
    found = postures(robot)
    order = sorted(range(len(found)), key=lambda i: -w(found[i]))
    return [found[i].copy() for i in order]


def task_start(robot: Robot, frame: str, axes: list[int]) -> np.ndarray:
    """The most manipulable of `CANDIDATES` seeded postures (middle half of the ranges)."""
    return task_starts(robot, frame, axes)[0]


def task_circle(robot: Robot, frame: str, axes: list[int], fraction: float,
                theta0: np.ndarray | None = None) -> Placement:
    """The task-space circle of the module docstring; axes: the tracked world axes;
    theta0: the start posture (default: the most manipulable candidate)."""
    start = task_start(robot, frame, axes) if theta0 is None else theta0
    return Placement(start, fraction * reach(robot, frame)[1], (0, 1))


def reach(robot: Robot, frame: str) -> tuple[np.ndarray, float]:
    """(centre [m], radius [m]): the frame stays within this ball around the first joint,
    summing the distances between successive joint origins down the chain to the frame."""
    model, data = robot.model, robot.data
    pin.framesForwardKinematics(model, data, robot.neutral())
    chain, j = [], model.frames[robot.frame_id(frame)].parentJoint
    while j > 0:
        chain.append(j)
        j = model.parents[j]
    chain.reverse()
    points = [data.oMi[j].translation for j in chain] + [data.oMf[robot.frame_id(frame)].translation]
    radius = sum(float(np.linalg.norm(b - a)) for a, b in zip(points[:-1], points[1:]))
    return points[0].copy(), radius
