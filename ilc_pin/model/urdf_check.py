"""Checks of a URDF's tree and physics before Pinocchio sees it.

Pinocchio (through urdfdom) builds a model from files that are not physically meaningful
without a word: a NaN mass becomes a massless link, a negative mass or a non-positive-
definite inertia runs, a zero joint axis or a lower limit above the upper one is kept, and
an XML entity (`<!ENTITY m "2">`) reads as 0. A tree error (a joint naming a missing link)
gives only urdfdom's C++ lines on stderr. `check_urdf_text` refuses all of these with an
error naming the link or joint and how to fix it:

- no DTD or entity declarations (urdfdom does not expand them);
- tree: links and joints named and unique, every joint's parent and child exist, every
  link has at most one parent joint, one root link, no loops;
- joints: a known type; finite origins; a finite, non-zero axis (a non-unit axis is
  accepted and normalised, as Pinocchio does); lower <= upper; non-negative velocity,
  effort, damping and friction;
- every number within a bound no robot reaches (`MAX_LENGTH`, `MAX_MASS`, ...: lengths,
  angles, limits, velocities, efforts, friction, masses, inertias), so that a finite but
  absurd value (1e308) cannot overflow later;
- inertials: finite, non-negative mass; symmetric positive semidefinite inertia whose
  principal moments satisfy the triangle inequality (I1 + I2 >= I3); a link that moves
  (the child of a non-fixed joint, with the links fixed to it) has a positive mass, and
  each of its inertials with mass a positive-definite inertia.

`native_stderr()` keeps what C++ libraries print on stderr (file descriptor 2) out of the
terminal, so a caller can include it in its own error message.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ilc_pin.errors import RobotError

if TYPE_CHECKING:  # the parser loads only when a URDF is checked (start-up time)
    import xml.etree.ElementTree as ET

JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
MAX_PROBLEMS = 5

# Bounds on every number a model uses. Beyond them nothing physical is meant, and they keep
# the arithmetic finite with room to spare: M(q) (masses times squared lengths), its
# inverse, the friction's RK4 sub-steps, limit ranges (upper - lower). Each is far above the
# largest value among the 74 robots of the registry (in brackets).
#: Joint and inertial origins [m] [1 m]: 1 km is beyond any robot.
MAX_LENGTH = 1e3
#: Origin roll, pitch, yaw [rad] [4.7]: an angle of 1000 rad is a typo, not a pose.
MAX_ANGLE = 1e3
#: Position limits [rad or m] [1e16, written for "no limit"].
MAX_POSITION = 1e20
#: Velocity limits [rad/s or m/s] [1e4].
MAX_VELOCITY = 1e6
#: Effort limits [N m or N] [5e4]: no actuator gives a GN m.
MAX_EFFORT = 1e9
#: Viscous damping [N m s/rad] and Coulomb friction [N m] [2e4 and 12].
MAX_FRICTION = 1e6
#: Masses [kg] [116]: a link of 1000 t is no robot.
MAX_MASS = 1e6
#: Inertia tensor entries [kg m^2] [9.2].
MAX_INERTIA = 1e6


class _Problems(list[str]):
    def add(self, text: str) -> None:
        self.append(text)


def check_urdf_file(path: Path) -> ET.Element:
    """`check_urdf_text` of a file; returns the parsed <robot> element."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise RobotError(f"cannot read URDF {path}: {exc.strerror or exc}") from exc
    return check_urdf_text(raw, str(path))


def check_urdf_text(raw: bytes, name: str) -> ET.Element:
    """Parse URDF bytes and check tree and physics; `RobotError` listing the problems."""
    if b"<!DOCTYPE" in raw or b"<!ENTITY" in raw:
        raise RobotError(f"URDF {name} declares a DTD or XML entities (<!DOCTYPE>/<!ENTITY>); "
                         "Pinocchio's URDF parser does not expand them (a value like &m; "
                         "silently reads as 0): write the values out and remove the "
                         "declarations")
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(raw)
    except ET.ParseError as exc:
        raise RobotError(f"malformed URDF {name}: not well-formed XML: {exc}; fix the file "
                         "(an unclosed tag or a stray character)") from None
    if root.tag != "robot":
        raise RobotError(f"malformed URDF {name}: the root element is <{root.tag}>, "
                         "expected <robot>")
    problems = _Problems()
    moving = _check_tree(root, problems)
    if not problems:
        _check_joints(root, problems)
        _check_inertials(root, moving, problems)
    if problems:
        shown = "; ".join(problems[:MAX_PROBLEMS])
        more = f" (and {len(problems) - MAX_PROBLEMS} more)" if len(problems) > MAX_PROBLEMS else ""
        raise RobotError(f"invalid URDF {name}: {shown}{more}. Fix the file; every moving "
                         "link needs a positive mass and a physically valid inertia")
    return root


# ---- tree ---------------------------------------------------------------------------

def _check_tree(root: ET.Element, problems: _Problems) -> dict[str, str]:
    """Check names and the tree; returns {link: joint} for every link that moves with a
    non-fixed joint (the joint's child and the links fixed below it)."""
    links = [el.get("name") for el in root.findall("link")]
    joints = root.findall("joint")
    if any(not n for n in links):
        problems.add("a <link> has no name")
    if any(not j.get("name") for j in joints):
        problems.add("a <joint> has no name")
    for kind, names in (("link", links), ("joint", [j.get("name") for j in joints])):
        twice = sorted({n for n in names if n and names.count(n) > 1})
        if twice:
            problems.add(f"{kind} names {', '.join(map(repr, twice))} are used more than once; "
                         f"every {kind} needs its own name")
    if not links:
        problems.add("it has no <link>")
    if problems:
        return {}
    known = set(links)
    parent_of: dict[str, str] = {}  # child link -> joint
    children: dict[str, list[ET.Element]] = {n: [] for n in links}
    for j in joints:
        name = j.get("name")
        p, c = j.find("parent"), j.find("child")
        p_link = p.get("link") if p is not None else None
        c_link = c.get("link") if c is not None else None
        if not p_link or not c_link:
            problems.add(f"joint '{name}' needs <parent link=...> and <child link=...>")
            continue
        for role, link in (("parent", p_link), ("child", c_link)):
            if link not in known:
                problems.add(f"joint '{name}' names {role} link '{link}', which is not defined "
                             f"(links: {', '.join(links[:20])})")
        if p_link == c_link:
            problems.add(f"joint '{name}' connects link '{p_link}' to itself")
        if c_link in parent_of:
            problems.add(f"link '{c_link}' is the child of joints '{parent_of[c_link]}' and "
                         f"'{name}'; a link has one parent joint (URDF is a tree)")
        if j.get("type") not in JOINT_TYPES:
            problems.add(f"joint '{name}' has type {j.get('type')!r}; types: "
                         f"{', '.join(JOINT_TYPES)}")
        parent_of.setdefault(c_link, name)  # type: ignore[arg-type]
        if p_link in children:
            children[p_link].append(j)
    if problems:
        return {}
    roots = [n for n in links if n not in parent_of]
    if len(roots) > 1:
        problems.add(f"it has {len(roots)} root links ({', '.join(roots[:10])}); connect "
                     "them with joints so that one link is the root of the tree")
        return {}
    reached: dict[str, str | None] = {}  # link -> the non-fixed joint moving it (or None)
    stack = [(r, None) for r in roots]
    while stack:
        link, mover = stack.pop()
        reached[link] = mover
        for j in children[link]:
            child = j.find("child").get("link")  # type: ignore[union-attr]
            if child not in reached:
                stack.append((child, mover if j.get("type") == "fixed" else j.get("name")))
    loop = [n for n in links if n not in reached]
    if loop:
        problems.add(f"joints form a loop through links {', '.join(loop[:10])}; a URDF is a "
                     "tree with one root")
    return {link: mover for link, mover in reached.items() if mover is not None}


# ---- joints -------------------------------------------------------------------------

def _numbers(el: ET.Element | None, attr: str, default: str, n: int, what: str,
             problems: _Problems, bound: float, unit: str) -> np.ndarray | None:
    """The n numbers of attribute `attr` (default if missing), or None after adding a
    problem: not n finite numbers, or one beyond +-bound."""
    text = default if el is None else el.get(attr, default)
    try:
        values = np.array([float(x) for x in text.split()], float)
    except ValueError:
        values = np.array([])
    if values.shape != (n,) or not np.isfinite(values).all():
        problems.add(f"{what} {attr}={text[:60]!r} must be {n} finite number{'s' * (n > 1)}")
        return None
    if (np.abs(values) > bound).any():
        problems.add(f"{what} {attr}={text[:60]!r} is beyond {bound:g} {unit}, more than any "
                     "robot has: fix the value (a unit or exponent typo?)")
        return None
    return values


def _origin(origin: ET.Element | None, what: str, problems: _Problems) -> None:
    _numbers(origin, "xyz", "0 0 0", 3, what, problems, MAX_LENGTH, "m")
    _numbers(origin, "rpy", "0 0 0", 3, what, problems, MAX_ANGLE, "rad")


def _check_joints(root: ET.Element, problems: _Problems) -> None:
    for j in root.findall("joint"):
        name, kind = j.get("name"), j.get("type")
        what = f"joint '{name}'"
        _origin(j.find("origin"), f"{what} <origin>", problems)
        if kind == "fixed":
            continue
        axis_el = j.find("axis")
        if axis_el is not None and "xyz" not in axis_el.attrib:  # urdfdom reads (0, 0, 0)
            problems.add(f"{what} has an <axis> without xyz, which urdfdom reads as a zero "
                         "axis; write e.g. <axis xyz=\"0 0 1\"/> (no <axis> means x)")
            continue
        axis = _numbers(axis_el, "xyz", "1 0 0", 3, f"{what} <axis>", problems, MAX_LENGTH,
                        "(a direction)")
        if axis is not None and float(np.linalg.norm(axis)) < 1e-9:
            problems.add(f"{what} has a zero axis; give the direction it turns or slides "
                         "about, e.g. <axis xyz=\"0 0 1\"/>")
        limit = j.find("limit")
        if limit is not None:
            values = {}
            for attr, bound, unit in (("lower", MAX_POSITION, "rad or m"),
                                      ("upper", MAX_POSITION, "rad or m"),
                                      ("velocity", MAX_VELOCITY, "rad/s or m/s"),
                                      ("effort", MAX_EFFORT, "N m or N")):
                v = _numbers(limit, attr, "0", 1, f"{what} <limit>", problems, bound, unit)
                values[attr] = None if v is None else float(v[0])
            lo, hi = values["lower"], values["upper"]
            if kind in ("revolute", "prismatic") and lo is not None and hi is not None \
                    and lo > hi:
                problems.add(f"{what}: lower limit {lo:g} is above upper limit {hi:g}; swap them")
            for attr in ("velocity", "effort"):
                v = values[attr]
                if v is not None and v < 0:
                    problems.add(f"{what}: <limit {attr}> is {v:g}; it must be >= 0")
        dynamics = j.find("dynamics")
        if dynamics is not None:
            for attr, unit in (("damping", "N m s/rad"), ("friction", "N m")):
                v = _numbers(dynamics, attr, "0", 1, f"{what} <dynamics>", problems,
                             MAX_FRICTION, unit)
                if v is not None and v[0] < 0:
                    problems.add(f"{what}: <dynamics {attr}> is {v[0]:g}; friction "
                                 "coefficients must be >= 0")


# ---- inertials ----------------------------------------------------------------------

def _check_inertials(root: ET.Element, moving: dict[str, str], problems: _Problems) -> None:
    """Links of the root body never move (only finite, non-negative masses are checked);
    links fixed to a moving body need a positive semidefinite inertia; the child link of
    each non-fixed joint a positive-definite one satisfying the triangle inequality, and
    its body (with the links fixed to it) a positive mass."""
    child = {j.find("child").get("link"): j.get("name")  # type: ignore[union-attr]
             for j in root.findall("joint") if j.get("type") != "fixed"}
    body_mass: dict[str, float] = {}
    for link in root.findall("link"):
        name = link.get("name", "")
        what = f"link '{name}'"
        inertial = link.find("inertial")
        mass = 0.0
        if inertial is not None:
            _origin(inertial.find("origin"), f"{what} <inertial><origin>", problems)
            m = _numbers(inertial.find("mass"), "value", "0", 1, f"{what} <mass>", problems,
                         math.inf, "kg")
            mass = 0.0 if m is None else float(m[0])
            if mass < 0:
                problems.add(f"{what} has a negative mass {mass:g}; a mass is > 0 (kg)")
            elif mass > MAX_MASS:
                problems.add(f"{what} has a mass of {mass:g} kg, beyond {MAX_MASS:g} kg (more "
                             "than any robot link): fix the value (kg, not g?)")
            if name in moving:
                _check_inertia(inertial.find("inertia"), what, name in child and mass > 0,
                               problems)
        if name in moving:
            body_mass[moving[name]] = body_mass.get(moving[name], 0.0) + max(mass, 0.0)
    for link, joint in child.items():
        if not body_mass.get(joint, 0.0) > 0:
            problems.add(f"link '{link}' moves with joint '{joint}' but has no mass (mass 0 "
                         "or no <inertial>); give it a positive mass and inertia")


def _check_inertia(el: ET.Element | None, what: str, moving_link: bool,
                   problems: _Problems) -> None:
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    values = {}
    for key in keys:
        text = "0" if el is None else el.get(key, "0")
        try:
            values[key] = float(text)
        except ValueError:
            values[key] = math.nan
    if not all(math.isfinite(v) for v in values.values()):
        problems.add(f"{what} <inertia> has a value that is not a finite number")
        return
    big = [k for k, v in values.items() if abs(v) > MAX_INERTIA]
    if big:
        problems.add(f"{what} <inertia> {', '.join(big)} beyond {MAX_INERTIA:g} kg m^2 (more "
                     "than any robot link): fix the value")
        return
    v = values
    inertia = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]],
                        [v["ixz"], v["iyz"], v["izz"]]])
    moments = np.linalg.eigvalsh(inertia)
    tol = 1e-6 * float(np.abs(moments).max()) + 1e-12
    shown = ", ".join(f"{x:.3g}" for x in moments)
    if moments[0] < -tol or (moving_link and moments[0] <= 0):
        kind = "positive definite" if moving_link else "positive semidefinite"
        problems.add(f"{what} <inertia> is not {kind} (principal moments {shown} kg m^2); "
                     "check its signs and values")
    elif moving_link and moments[0] + moments[1] < moments[2] - tol:
        problems.add(f"{what} <inertia> breaks the triangle inequality: principal moments "
                     f"{shown} kg m^2 need I1 + I2 >= I3, as every real body has")


# ---- stderr of C++ libraries --------------------------------------------------------

@contextlib.contextmanager
def native_stderr() -> Iterator[list[str]]:
    """Redirect file descriptor 2 (where urdfdom and other C++ code print) into a buffer;
    yields a list that holds the captured text once the block ends."""
    captured: list[str] = []
    with tempfile.TemporaryFile() as buffer:
        saved = os.dup(2)
        os.dup2(buffer.fileno(), 2)
        try:
            yield captured
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            buffer.seek(0)
            captured.append(buffer.read().decode(errors="replace").strip())
