"""YAML -> validated, frozen configuration. The only module that reads YAML configs.

Validation is strict: unknown keys, wrong types and non-finite numbers are errors that name
the field's path (`learning.updates[0].L`) and what was expected. Shapes that depend on the
robot (gains, start vectors) are checked when the experiment is built (`experiment.py`),
with the same kind of message.
"""

from __future__ import annotations

import math
import re
import types
import typing
from pathlib import Path
from typing import Annotated, Any, Literal, Sequence, Union

from ilc_pin.config.schema import (AfterValidator, Field, NonNegativeFloat, PlainValidator,
                                   PositiveFloat, PositiveInt, Section, SchemaError,
                                   section_validator)

from ilc_pin.config.safe_yaml import YamlError, check_plain, format_loc, read_yaml_file
from ilc_pin.errors import ConfigError, cut

#: A config's `name` names its result folder runs/<name>: a plain file name, never a path.
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]{0,127}")
NAME_RULE = ("a plain file name of at most 128 letters, digits, '.', '_', '+' and '-', "
             "starting with a letter or digit (no '/', no '..', not empty), because it "
             "names the result folder runs/<name>")


ROBOT_PLACEHOLDER = "{robot}"
"""In a config's `name`, replaced by the robot's short name (`robot_label`): a template's
runs of two arms go into two folders (`name: "{robot}_joint_circle"`)."""


def robot_label(source: str) -> str:
    """A robot source's short name: a registry name as given, a URDF path's file stem;
    characters a folder name cannot hold become '_'."""
    stem = Path(source).stem if source.lower().endswith(".urdf") or "/" in source else source
    return re.sub(r"[^A-Za-z0-9._+-]", "_", stem)[:64] or "robot"


def _with_robot_name(data: dict[str, Any]) -> dict[str, Any]:
    name, robot = data.get("name"), data.get("robot")
    source = robot.get("source") if isinstance(robot, dict) else None
    if not (isinstance(name, str) and ROBOT_PLACEHOLDER in name and isinstance(source, str)):
        return data
    return {**data, "name": name.replace(ROBOT_PLACEHOLDER, robot_label(source))}


def check_name(name: str) -> str:
    """`name` if it is a safe result folder name (NAME_PATTERN), else a ValueError."""
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name):
        raise ValueError(f"name {cut(repr(name))} is not allowed: it must be {NAME_RULE}")
    return name


MAX_SAMPLES = 10_000_000
"""At most this many samples N = T / dt per trial."""
#: Longest sample period [s]: no arm is controlled at less than 1 Hz, and a longer dt
#: overflows the friction's sub-step count (dt times its fastest rate).
MAX_DT = 1.0


def _rectangular(value: Any) -> Any:
    """A list of rows must be a matrix: no empty row, every row of the same length."""
    if isinstance(value, list) and value and isinstance(value[0], list):
        lengths = [len(row) for row in value]
        if min(lengths) == 0 or len(set(lengths)) > 1:
            raise ValueError(f"a matrix needs rows of equal, non-zero length; the rows have "
                             f"lengths {lengths[:20]}{' ...' if len(lengths) > 20 else ''}")
    return value


Matrix = Annotated[list[list[float]], AfterValidator(_rectangular)]
"""A full matrix, as a list of rows of equal length."""

Gain = Annotated[Union[float, list[float], list[list[float]]], AfterValidator(_rectangular)]
"""A gain matrix: a scalar (times identity), a vector (diagonal) or a full matrix."""


def _path_text(value: str) -> str:
    if "\x00" in value:
        raise ValueError("contains a NUL character; give a robot name or a file path")
    if len(value) > 4096:
        raise ValueError(f"is {len(value)} characters long; a name or path has at most 4096")
    return value


PathStr = Annotated[str, AfterValidator(_path_text)]
"""A robot name or file path: no NUL character, at most 4096 characters."""


class Strict(Section):
    """Base of every config section: unknown keys are errors, values are frozen.

    Validation is strict (`schema.py`), for every section: booleans and strings are not
    numbers, a float is not an integer (an integer is a float), a number is not a string,
    numbers are finite. Literal integer choices (`law: 1`) refuse booleans too
    (`parse_config` checks them after validation, since Python's True == 1).
    """


def _int_literals(annotation: Any) -> list[Any]:
    """The integer choices of a Literal (also inside Optional/Union/Annotated)."""
    origin = typing.get_origin(annotation)
    if origin is Literal:
        return [a for a in typing.get_args(annotation)
                if isinstance(a, int) and not isinstance(a, bool)]
    if origin in (Union, types.UnionType, Annotated):
        return [c for a in typing.get_args(annotation) for c in _int_literals(a)]
    return []


class InertiaCfg(Strict):
    """Change one link's inertial parameters (exactly one of scale, mass)."""

    link: str
    scale: PositiveFloat | None = None
    mass: PositiveFloat | None = None

    @section_validator(mode="after")
    def _one(self) -> "InertiaCfg":
        if (self.scale is None) == (self.mass is None):
            raise ValueError("give exactly one of 'scale' or 'mass'")
        return self


class PayloadCfg(Strict):
    frame: str
    mass: PositiveFloat
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


class RobotCfg(Strict):
    """source: a robot name (`ilc-pin robots`) or a URDF path (relative to the config file,
    or to example-robot-data's robots/ folder). locked_joints: joints held at their neutral
    position (default: the registry's); active_joints: lock every other joint instead (a
    leg or an arm of a floating-base robot, its root fixed)."""

    source: PathStr
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    locked_joints: list[str] | None = None
    active_joints: list[str] | None = None
    inertia: list[InertiaCfg] = []
    payloads: list[PayloadCfg] = []
    damping: dict[str, NonNegativeFloat] = {}

    @section_validator(mode="after")
    def _unique_locked(self) -> "RobotCfg":
        twice = sorted({j for j in self.locked_joints or [] if self.locked_joints.count(j) > 1})
        if twice:
            raise ValueError(f"'locked_joints' names {', '.join(map(repr, twice))} more than "
                             "once; list each joint once")
        return self


class PDServoCfg(Strict):
    """A position-controlled robot's joint servo (channel `position`): the joint torque
    u = Kp (q_cmd - q) + Kv (v_ref - q_dot) [+ g(q)], q_cmd the commanded joint positions,
    v_ref the reference velocity; gravity_compensation: the servo adds g(q) itself."""

    type: Literal["pd"]
    Kp: Gain
    Kv: Gain
    gravity_compensation: bool = True


class SecondOrderServoCfg(Strict):
    """An ideal servo per joint: q_ddot = w^2 (q_cmd - q) + 2 zeta w (v_ref - q_dot),
    w = 2 pi bandwidth_hz, zeta = damping (the robot's dynamics are hidden by the servo)."""

    type: Literal["second_order"]
    bandwidth_hz: Union[PositiveFloat, list[PositiveFloat]]
    damping: Union[PositiveFloat, list[PositiveFloat]] = 0.7


ServoCfg = Annotated[Union[PDServoCfg, SecondOrderServoCfg], Field(discriminator="type")]


class ChannelCfg(Strict):
    """What the robot accepts (`channel.py`). torque: the command is a joint torque added to
    the robot's own controller output (`feedback`); robot_compensates lists model terms the
    robot adds itself (Franka: gravity), which the command leaves out. position: the
    learned signal is an offset [rad] to the commanded joint positions, the command is
    q_ref + offset, and `servo` models the robot's joint servo (the learner's model of it)."""

    type: Literal["torque", "position"] = "torque"
    robot_compensates: list[Literal["gravity"]] = []
    servo: ServoCfg | None = None

    @section_validator(mode="after")
    def _fields(self) -> "ChannelCfg":
        if self.type == "position" and self.servo is None:
            raise ValueError("channel 'position' needs 'servo' (the robot's joint servo: "
                             "{type: pd, Kp, Kv} or {type: second_order, bandwidth_hz})")
        if self.type == "torque" and self.servo is not None:
            raise ValueError("channel 'torque' takes no 'servo' (the robot's feedback is "
                             "'feedback'); use type: position for a position-controlled arm")
        if self.type == "position" and self.robot_compensates:
            raise ValueError("'robot_compensates' belongs to channel 'torque'; a position "
                             "servo's gravity compensation is servo.gravity_compensation")
        return self


class PlantCfg(Strict):
    """The plant. torque: rigid body dynamics of `robot` (default: the learner's robot
    config, i.e. an exact model); kinematic: the paper's model (18) with damping D;
    mujoco: `robot`'s URDF simulated by MuJoCo (section `mujoco`, optional extra
    ilc_pin[mujoco]). substeps: RK4 steps per sample of the torque plant (and of the
    learner's model); auto: as many as the URDF friction needs to be stable at dt
    (gains.py), usually 1. servo: the plant's own joint servo for channel `position`
    (default: channel.servo, i.e. the learner knows it exactly); its type must match
    channel.servo's."""

    type: Literal["torque", "kinematic", "mujoco", "external", "franka"] = "torque"
    robot: RobotCfg | None = None
    damping: Gain = 0.0
    substeps: Union[Literal["auto"], PositiveInt] = "auto"
    servo: ServoCfg | None = None
    mujoco: "MujocoCfg | None" = None
    external: "ExternalCfg | None" = None
    franka: "FrankaCfg | None" = None

    @section_validator(mode="after")
    def _sections(self) -> "PlantCfg":
        for name in ("mujoco", "external", "franka"):
            if getattr(self, name) is not None and self.type != name:
                raise ValueError(f"section '{name}' belongs to plant type '{name}', not "
                                 f"'{self.type}'")
        if self.type == "external" and self.external is None:
            raise ValueError("plant type 'external' needs section 'external' with 'object' "
                             "(module:attribute) or 'program' (a command line)")
        if self.type == "franka" and self.franka is None:
            raise ValueError("plant type 'franka' needs section 'franka' with at least "
                             "'host' (the arm's FCI address, e.g. 172.16.0.2)")
        return self


class FrankaCfg(Strict):
    """A Franka arm (FR3 or Panda) driven through libfranka plays every trial of `ilc-pin
    run` (`session/franka.py`, optional extra ilc_pin[franka]). host: the FCI address (port
    1337); realtime: `enforce` (libfranka refuses a kernel without realtime scheduling, as
    a real arm needs) or `ignore` (a simulator); interface: `torque` (the config's joint PD
    runs in the 1 kHz callback) or `joint_impedance` (reference q, dq tracked with
    `stiffness` [N m/rad] and `damping` [N m s/rad], which must be the config's feedback
    gains, plus the learned torque; the robot model's Coriolis torque is added);
    speed_factor: fraction (0, 1] of the arm's joint velocity and acceleration limits for
    the move to q0; start_tolerance [rad]: the largest |q - q0| at the end of that move for
    a trial to start; settle_time [s]: the longest wait at q0 for the arm to come to rest;
    recover: run libfranka's automatic error recovery before every trial; max_missed_run:
    the most consecutive 1 ms cycles a trial may miss (the client late for the robot's
    state; more is played again, at most `retries` times); connect_timeout
    [s]: how long to wait for the FCI server to answer (at most 5 s; with the handshake
    probe a missing or silent server is reported within 10 s); priority: the SCHED_FIFO
    priority (1-99) the client's 1 kHz loop (the move to q0 and the trial) runs at, so that
    no other process on the control PC delays a tick, as libfranka's own control loop does
    with `realtime: enforce`; 0 keeps normal scheduling. Where the operating system does not
    allow it (no root, no `rtprio` limit), `enforce` stops the run and says how to allow
    it, `ignore` warns once and goes on; homing: how the arm moves to q0, `torque` (a
    quintic path tracked in libfranka's torque control, then the trial in the same
    control) or `franky` (franky-control's JointMotion on the robot's joint position
    interface at relative dynamics factor `speed_factor`, in a child process, then a wait
    at rest; needs franky-control, in ilc_pin[franka]); keep_cpus_awake: while the loop
    runs at realtime priority, ask the kernel (PM QoS, /dev/cpu_dma_latency) to keep every
    CPU out of deep idle states, as realtime test tools do: the tick then starts with warm
    caches (docs/guide/franka.md has what it changed against the simulator)."""

    host: str
    client: Literal["pylibfranka"] = "pylibfranka"
    realtime: Literal["enforce", "ignore"] = "enforce"
    interface: Literal["torque", "joint_impedance"] = "torque"
    stiffness: list[PositiveFloat] | None = None
    damping: list[NonNegativeFloat] | None = None
    speed_factor: Annotated[float, Field(gt=0.0, le=1.0)] = 0.2
    start_tolerance: PositiveFloat = 1e-3
    settle_time: PositiveFloat = 3.0
    recover: bool = True
    max_missed_run: Annotated[int, Field(ge=0, le=10)] = 5
    retries: Annotated[int, Field(ge=0)] = 2
    connect_timeout: Annotated[float, Field(gt=0.0, le=5.0)] = 3.0
    priority: Annotated[int, Field(ge=0, le=99)] = 80
    homing: Literal["torque", "franky"] = "torque"
    keep_cpus_awake: bool = True

    @section_validator(mode="after")
    def _gains(self) -> "FrankaCfg":
        has = (self.stiffness is not None, self.damping is not None)
        if self.interface == "joint_impedance" and not all(has):
            raise ValueError("interface 'joint_impedance' needs 'stiffness' and 'damping' "
                             "(7 values each, the impedance the arm tracks q_ref with)")
        if self.interface == "torque" and any(has):
            raise ValueError("'stiffness' and 'damping' belong to interface "
                             "'joint_impedance'; the torque interface's gains are 'feedback'")
        return self


class ExternalCfg(Strict):
    """A robot outside the process (`external.py`) plays every trial of `ilc-pin run`:
    object: "module:attribute", a Python object with play(command) (and optionally
    start(q0, v0)), or a class/factory called with `options` that makes one; or program:
    a command line run once per trial that reads the command file and writes the measured
    file ({command}, {measured}, {iteration} in its arguments are replaced by them; without
    {command} and {measured} their paths are appended), in `measured_format`, within
    `timeout` seconds; it runs in `cwd` (default: the config file's folder)."""

    object: str | None = None
    options: dict[str, Any] = {}
    program: list[str] | None = None
    measured_format: Literal["csv", "npz", "bag", "ros2"] = "csv"
    timeout: PositiveFloat = 600.0
    cwd: str | None = None

    @section_validator(mode="after")
    def _one(self) -> "ExternalCfg":
        if (self.object is None) == (self.program is None):
            raise ValueError("give exactly one of 'object' (module:attribute) or 'program' "
                             "(a command line, a list of arguments)")
        if self.program is not None and not self.program:
            raise ValueError("'program' is empty: give the command line as a list, e.g. "
                             "[python, robot.py]")
        if self.object is not None and (":" not in self.object or self.object.count(":") > 1):
            raise ValueError(f"'object' must be 'module:attribute', got {self.object!r}")
        if self.object is None and self.options:
            raise ValueError("'options' are keyword arguments for 'object'; a program takes "
                             "its options on its command line")
        return self


class TimeCfg(Strict):
    dt: PositiveFloat
    T: PositiveFloat

    @section_validator(mode="after")
    def _multiple(self) -> "TimeCfg":
        if not self.dt <= MAX_DT:
            raise ValueError(f"dt = {self.dt:g} s is longer than {MAX_DT:g} s; a sample "
                             "period is the control loop's (1 ms to 10 ms on an arm)")
        n = self.T / self.dt
        if not n >= 1:
            raise ValueError(f"T = {self.T:g} s is shorter than dt = {self.dt:g} s; a trial "
                             "has at least one sample: choose T = k * dt with k >= 1")
        if not n <= MAX_SAMPLES:
            raise ValueError(f"T / dt = {n:.3g} samples per trial; at most {MAX_SAMPLES:.0e} "
                             "(raise dt or shorten T)")
        if abs(n - round(n)) > 1e-6 * max(1.0, n):
            raise ValueError(f"T = {self.T} s is not a multiple of dt = {self.dt} s "
                             f"(T/dt = {n:.6g}); choose T = k * dt")
        return self

    @property
    def N(self) -> int:
        return int(round(self.T / self.dt))


class CircleRef(Strict):
    """Paper eq. (17): r1 = [a (1 - cos th); a sin th] + r1(0) in coordinates `axes`, th = w t;
    at_rest: th = w (t - T/(2 pi) sin(2 pi t / T)) instead, so the circle starts and ends at
    rest (as a real arm must) with the same mean rate w."""

    type: Literal["circle"]
    amplitude: float
    omega: float
    start: list[float] | None = None
    axes: tuple[int, int] = (0, 1)
    at_rest: bool = False


class RampStepRef(Strict):
    """Example 1C: velocity v_before until t_step, then v_after (continuous position)."""

    type: Literal["ramp_step"]
    v_before: list[float]
    v_after: list[float]
    t_step: PositiveFloat
    start: list[float] | None = None


class CosineRef(Strict):
    """r1 = start + amplitude (1 - cos wt) / 2 per coordinate: starts at rest."""

    type: Literal["cosine"]
    amplitude: list[float]
    omega: float
    start: list[float] | None = None


class RobotCircleRef(Strict):
    """The circle (17) placed relative to the robot (placement.py, for templates): joint
    output: in the two joints with the largest inertia, centred in their ranges, radius
    `fraction` of the smaller range; task output: of the tool frame from its most
    manipulable posture, radius `fraction` of the reach. The start posture follows."""

    type: Literal["robot_circle"]
    omega: float
    fraction: Annotated[float, Field(gt=0.0, le=0.25)] = 0.1


ReferenceCfg = Annotated[Union[CircleRef, RampStepRef, CosineRef, RobotCircleRef],
                         Field(discriminator="type")]


class InitialStateCfg(Strict):
    """q0: joint angles at t = 0, one per joint (nv values [rad or m], also for continuous
    joints; default: the reference start for joint outputs, the neutral configuration for
    task outputs, the placed start for robot_circle). velocity: `on_reference` (q_dot(0) = r2(0), or
    J^+ r2(0) in task space; "e0 = 0") or `at_rest` (q_dot(0) = 0)."""

    q0: list[float] | None = None
    velocity: Literal["on_reference", "at_rest"] = "on_reference"


class OutputCfg(Strict):
    """joint: y = [q; q_dot] (q: joint angles, nv values); task: y = [p; p_dot] of `frame`,
    p the chosen world axes. frame `auto`: the registry's tool frame (else the tip of the
    moving chain); axes `auto`: the world axes the frame can move along.
    singular_threshold: a trial whose manipulability falls below this fraction of w(q0)
    stops the run with "singular" (0 turns the check off)."""

    type: Literal["joint", "task"] = "joint"
    frame: str | None = None
    axes: Union[Literal["auto"], list[Literal["x", "y", "z"]]] = ["x", "y"]
    jacobian: Literal["full", "simplified"] = "full"
    singular_threshold: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.15


AutoGain = Union[Literal["auto"], Gain]
"""A gain, or `auto`: computed from the model at q0 (gains.py)."""


class FeedbackCfg(Strict):
    """none; pd: u_fb = Kp e1 + Kv e2; velocity_damping: u_fb = -Kv q_dot;
    task_pd (task-space outputs): u_fb = J^T (Kp e1 + Kv e2) - Kd q_dot + N Kn (q0 - q),
    N the null-space projector of J (Kn: posture stiffness of a redundant arm).
    Any gain may be `auto` (gains.py): Kp = w^2 M(q0), Kv = 2 w M(q0) (task space: the
    task inertia Lambda(q0)), w = 2 pi bandwidth_hz (default min(10 Hz, f_s / 50))."""

    type: Literal["none", "pd", "velocity_damping", "task_pd"] = "none"
    Kp: AutoGain | None = None
    Kv: AutoGain | None = None
    Kd: AutoGain | None = None
    Kn: AutoGain | None = None
    bandwidth_hz: PositiveFloat | None = None

    @section_validator(mode="after")
    def _gains(self) -> "FeedbackCfg":
        need = {"none": (), "pd": ("Kp", "Kv"), "velocity_damping": ("Kv",),
                "task_pd": ("Kp", "Kv")}[self.type]
        for name in need:
            if getattr(self, name) is None:
                raise ValueError(f"feedback type '{self.type}' needs '{name}'")
        return self


class SaturationCfg(Strict):
    """|u_i| <= limit: a number, one number per joint, or `urdf` (the effort limits)."""

    limit: Union[Literal["urdf"], PositiveFloat, list[PositiveFloat]]


class InertiaScaledCfg(Strict):
    """Operator b's constant gain from the learner's model at q0:
    L = (beta / dT) [ratio M(q0), M(q0)] (ratio in 1/s), i.e. a fraction beta of the
    inverse-dynamics (Newton) step on the velocity error, plus ratio times it on position."""

    beta: PositiveFloat
    ratio: NonNegativeFloat


class UpdateCfg(Strict):
    """One learning update: law 1 or 2 with operator a, b or c.

    a: damping (damped pseudoinverse), constant_inertia; b: L (nv x 2nv), or Lp and Lv,
    or inertia_scaled; c: Q (2m x 2m).
    """

    law: Literal[1, 2]
    operator: Literal["a", "b", "c"]
    constant_inertia: bool = False
    damping: NonNegativeFloat = 0.0
    L: Matrix | None = None
    Lp: Gain | None = None
    Lv: Gain | None = None
    Q: Gain | None = None
    inertia_scaled: InertiaScaledCfg | None = None

    @section_validator(mode="after")
    def _operator_fields(self) -> "UpdateCfg":
        if self.operator == "b":
            forms = [self.L is not None, self.Lp is not None or self.Lv is not None,
                     self.inertia_scaled is not None]
            if sum(forms) != 1:
                raise ValueError("operator 'b' needs exactly one of: 'L' (a matrix), "
                                 "'Lp' and 'Lv', or 'inertia_scaled'")
            if forms[1] and (self.Lp is None or self.Lv is None):
                raise ValueError("operator 'b' needs both 'Lp' and 'Lv'")
        if self.operator == "c" and self.Q is None:
            raise ValueError("operator 'c' needs 'Q'")
        allowed = {"a": {"constant_inertia", "damping"}, "b": {"L", "Lp", "Lv", "inertia_scaled", "damping"},
                   "c": {"Q"}}[self.operator]
        # fields of other operators are errors unless left at their defaults (a resolved
        # config lists every field, and must load again)
        extra = {k for k in self.fields_given - {"law", "operator"} if k not in allowed
                 and getattr(self, k) != type(self).section_fields[k].default}
        if extra:
            raise ValueError(f"operator '{self.operator}' does not use {sorted(extra)}; "
                             f"it takes {sorted(allowed)}")
        return self


class RedundancyCfg(Strict):
    """Gradient projection (eq. 16): u_k += alpha P_k grad w(q_{k+1}); `criteria` maps
    manipulability / joint_limits to their weights in w (maximised)."""

    alpha: PositiveFloat
    criteria: dict[Literal["manipulability", "joint_limits"], PositiveFloat] = {
        "manipulability": 1.0}

    @section_validator(mode="after")
    def _some(self) -> "RedundancyCfg":
        if not self.criteria:
            raise ValueError("'criteria' is empty: give manipulability and/or joint_limits")
        return self


class ConstraintsCfg(Strict):
    """Bounds on the next trial for constrained norm-optimal ILC (learning/constrained.py),
    as the update's linear model predicts it. effort: |applied input| [N m], `urdf` (the
    URDF effort limits times effort_factor, default: where the robot adds its own gravity
    torque to the input, `channel.robot_compensates: [gravity]`, on the joint's torque,
    input plus that gravity along the trial, which the safety gate checks against the
    same limits) or a number or one per joint (on the input alone), or null (no bound); rate: |rate of the applied input| [N m/s] (number or per joint; a Franka's
    FCI rejects above 1000); position_margin [rad]: bound the joint positions to the URDF
    limits shrunk by it (null: no bound); velocity_factor: bound |joint velocity| to the
    URDF velocity limits times it (null: no bound); model_passes: after the QP, run the
    learner's (nonlinear) model with the new input, the prediction the safety gate checks,
    and where its applied input leaves the effort or rate bound move the rows' bounds by
    the model's error and solve again, at most this many times (0, default: trust the
    linear model; each pass costs a model trial and a QP); feedforward_rate: with `rate`, bound the rate
    of the commanded feedforward by it too (the applied input's rate counts on the model's
    prediction of the feedback's reaction, which friction the model lacks can break)."""

    effort: Union[Literal["urdf"], NonNegativePerJoint, None] = "urdf"
    effort_factor: Annotated[float, Field(gt=0.0, le=1.0)] = 1.0
    rate: NonNegativePerJoint | None = None
    position_margin: NonNegativeFloat | None = None
    velocity_factor: Annotated[float, Field(gt=0.0, le=1.0)] | None = None
    model_passes: Annotated[int, Field(ge=0, le=10)] = 0
    feedforward_rate: bool = False


class NormOptimalCfg(Strict):
    """Norm-optimal ILC (learning/norm_optimal.py): minimise ||e_{i+1}||_Q^2 +
    ||u_{i+1} - u_i||_R^2 + ||u_{i+1}||_S^2 on the closed-loop linearization.
    Q: (2m x 2m) >= 0, R: (nv x nv) > 0, S: (nv x nv) >= 0 (each a number, a diagonal or a
    matrix); Q, R default to `auto` (gains.py: Q = diag(I, I / w^2) in the output's units,
    R = 0.1 G0^T Q_p G0 from the static gain G0 of the closed loop at q0);
    solver: riccati (O(N), default) or lifted (dense, O(N^3)); linearize: prediction
    (default: once, before trial 0, along the learner's model's predicted trial, so each
    update is only the affine Riccati sweep) or last_trial (exact, re-linearized along
    every trial); model_updates (prediction only, default 2): exact updates learned on the
    learner's own model before that trial is predicted (0: the first trial itself);
    constraints: bounds on the next trial (constrained ILC, a QP per update)."""

    law: Literal["norm_optimal"]
    Q: Union[Literal["auto"], Gain] = "auto"
    R: Union[Literal["auto"], Gain] = "auto"
    S: Gain = 0.0
    solver: Literal["riccati", "lifted"] = "riccati"
    linearize: Literal["last_trial", "prediction"] = "prediction"
    model_updates: Annotated[int, Field(ge=0, le=20)] | None = None
    constraints: ConstraintsCfg | None = None


class GradientCfg(Strict):
    """Gradient ILC with the model's adjoint (learning/gradient.py): du = step /
    ||G||_Q^2 G^T Q e on the closed-loop linearization. Q: (2m x 2m) >= 0 (default auto, as
    norm_optimal's); step: in (0, 2), 1 by default (the largest monotone step on the model
    is 2); linearize: prediction (once, along the learner's predicted first trial, default)
    or last_trial."""

    law: Literal["gradient"]
    Q: Union[Literal["auto"], Gain] = "auto"
    step: Annotated[float, Field(gt=0.0, lt=2.0)] = 1.0
    linearize: Literal["last_trial", "prediction"] = "prediction"


class ModelFreeCfg(Strict):
    """Model-free gradient ILC (learning/model_free.py, Huo et al.): after each learning
    trial the plant plays a probe, the trial's signal plus probe_scale times its
    time-reversed position error (per joint), and the time-reversed difference of the two
    responses is the cost's gradient, measured, not modelled. du = step / rho S R dy, rho
    the first probe's gain ||dy||_Q^2 / ||Q e1||^2. step: > 0, at most 2, default 1 (a
    full step along the first probe's measured gain); probe_scale: S [input units per rad],
    a number or one per joint, or `auto` (1 on the position channel, the feedback's Kp on
    the torque channel: the probe then moves each joint by about its error); weights: Q's
    diagonal on the position error per joint (default 1); baseline: `trial` (the learning
    trial is the probe's reference response: one probe per update, default) or `mean` (two
    probes: the trial's time-mean signal and the mean plus the scaled reversed error, as
    Huo et al.). Needs a joint-space output (each joint's error drives its own input)."""

    law: Literal["model_free_gradient"]
    step: Annotated[float, Field(gt=0.0, le=2.0)] = 1.0
    probe_scale: Union[Literal["auto"], PositiveFloat, list[PositiveFloat]] = "auto"
    weights: Union[PositiveFloat, list[PositiveFloat]] = 1.0
    baseline: Literal["trial", "mean"] = "trial"


UpdateItem = Annotated[Union[UpdateCfg, NormOptimalCfg, GradientCfg, ModelFreeCfg],
                       Field(discriminator="law")]


class QFilterCfg(Strict):
    """Zero-phase low-pass (Butterworth, forward-backward) on the updated feedforward."""

    cutoff_hz: PositiveFloat
    order: Annotated[int, Field(ge=1, le=8)] = 2


class PhaseCfg(Strict):
    """A phase of the run: `iterations` updates (or, if omitted, until J < tolerance).
    updates default to learning.updates; redundancy adds a gradient-projection term."""

    name: str
    updates: list[UpdateItem] | None = None
    iterations: PositiveInt | None = None
    redundancy: RedundancyCfg | None = None


class LearningCfg(Strict):
    """updates: summed each iteration (e.g. 1.a & 2.b). initial_u_ff: a .npy file of shape
    (N, nv) for trial 0 (default zeros). q_filter: u_ff^{i+1} = Q(u_ff^i + sum of updates)."""

    updates: list[UpdateItem] = []
    law1_boundary: Literal["one_sided", "repeat"] = "one_sided"
    redundancy: RedundancyCfg | None = None
    phases: list[PhaseCfg] | None = None
    initial_u_ff: PathStr | None = None
    q_filter: QFilterCfg | None = None


def _non_negative(value: Any) -> float | list[float]:
    values = value if isinstance(value, list) else [value]
    if not values or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                             for x in values):
        raise ValueError("expected a number or a list of numbers")
    if not all(math.isfinite(x) for x in values):
        raise ValueError("must be finite numbers (not nan or inf)")
    if min(values) < 0:
        raise ValueError("must be >= 0 (a standard deviation)")
    return [float(x) for x in values] if isinstance(value, list) else float(value)


PerJoint = Annotated[Any, PlainValidator(_non_negative)]
"""One non-negative value for every joint, or one per joint (shape checked at build)."""


def _non_negative_value(value: Any) -> float | list[float]:
    try:
        return _non_negative(value)
    except ValueError as exc:
        raise ValueError(str(exc).replace(" (a standard deviation)", "")) from None


NonNegativePerJoint = Annotated[Any, PlainValidator(_non_negative_value)]
"""One value >= 0 for every joint, or one per joint (shape checked at build)."""


class MujocoNoiseCfg(Strict):
    """Sensor noise of the MuJoCo robot: Gaussian standard deviations on q [rad] and
    q_dot [rad/s], drawn per physics step from (seed, trial index)."""

    q_std: PerJoint = 0.0
    v_std: PerJoint = 0.0
    seed: Annotated[int, Field(ge=0)] = 0


class MujocoCfg(Strict):
    """The MuJoCo plant (`mujoco_plant.py`): physics timestep [s] (time.dt must be a
    multiple), the robot controller's period control_timestep [s] (a multiple of timestep;
    default: timestep), integrator, and what the learner's model may lack: joint armature
    [kg m^2], Coulomb friction `frictionloss` [N m], damping [N m s/rad] (default: the
    URDF's), sensor noise. Per-joint values: one number or one per joint."""

    timestep: PositiveFloat = 0.001
    control_timestep: PositiveFloat | None = None
    integrator: Literal["rk4", "implicitfast", "implicit", "euler"] = "rk4"
    armature: NonNegativePerJoint = 0.0
    frictionloss: NonNegativePerJoint = 0.0
    damping: NonNegativePerJoint | None = None
    noise: MujocoNoiseCfg | None = None


class NoiseCfg(Strict):
    """Gaussian measurement noise on q [rad] and q_dot [rad/s] (standard deviations)."""

    q_std: PerJoint = 0.0
    v_std: PerJoint = 0.0


class InitialErrorCfg(Strict):
    """Plant initial state = nominal + offset (every trial) + Gaussian (new each trial)."""

    q: list[float] | None = None
    v: list[float] | None = None
    q_std: PerJoint = 0.0
    v_std: PerJoint = 0.0


class RepeatingDisturbanceCfg(Strict):
    """d(t) = constant + amplitude sin(2 pi frequency_hz t + phase) [N m], every trial."""

    constant: list[float] | None = None
    amplitude: list[float] | None = None
    frequency_hz: NonNegativeFloat = 0.0
    phase: float = 0.0


class NonRepeatingDisturbanceCfg(Strict):
    """White Gaussian torque [N m], held over each sample, new in every trial."""

    std: PerJoint


class DisturbanceCfg(Strict):
    repeating: RepeatingDisturbanceCfg | None = None
    non_repeating: NonRepeatingDisturbanceCfg | None = None


class ConditionsCfg(Strict):
    """Non-ideal conditions of the plant (the learner's model knows none of them). Random
    parts are drawn from (seed, trial index): a resumed run sees the same values."""

    seed: Annotated[int, Field(ge=0)] = 0
    noise: NoiseCfg | None = None
    initial_error: InitialErrorCfg | None = None
    disturbance: DisturbanceCfg | None = None


class SafetyCfg(Strict):
    """The safety gate of `ilc-pin step` (`safety.py`): the next trial, predicted with the
    learner's model, must stay within joint position limits [q_min, q_max] shrunk by
    position_margin, |q_dot| <= v_max and |effort| <= effort_max (each null: the URDF's),
    change the learned signal by at most max_delta per iteration (null: 0.5 x the effort
    limit for torque, 0.1 rad for position) and, if rate_limit is set, by at most
    rate_limit per second within a trial. A measured trial must start within
    start_tolerance [rad] of q0: farther is a warning, or a refusal when start_strict."""

    q_min: list[float] | None = None
    q_max: list[float] | None = None
    position_margin: NonNegativeFloat = 0.0
    v_max: Union[PositiveFloat, list[PositiveFloat], None] = None
    effort_max: Union[PositiveFloat, list[PositiveFloat], None] = None
    max_delta: Union[PositiveFloat, list[PositiveFloat], None] = None
    rate_limit: Union[PositiveFloat, list[PositiveFloat], None] = None
    start_tolerance: PositiveFloat = 0.01
    start_strict: bool = False


class StopCfg(Strict):
    tolerance: PositiveFloat = 1e-4
    max_iterations: Annotated[int, Field(ge=0)] = 50
    patience: PositiveInt | None = None
    min_improvement: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.0
    J_factor: Annotated[float, Field(gt=1.0)] = 1e6
    """A trial whose J exceeds J_factor times trial 0's diverged (so J_factor > 1)."""
    state_limit: PositiveFloat = 1e3


class PaperCfg(Strict):
    """What the paper reports for this configuration (for `ilc-pin reproduce`)."""

    example: str
    row: str
    J_over_1e4: float | None = None
    iterations: int | None = None
    manipulability_before: float | None = None
    manipulability_after: float | None = None
    reading: str = ""


class DifferentiatorCfg(Strict):
    """Velocity from positions: a Savitzky-Golay derivative, the slope of a least-squares
    polynomial of `order` fitted over a centred window of `window` seconds of the log (zero
    phase; exact for polynomials up to `order`; the wider the window, the less noise)."""

    type: Literal["savitzky_golay"] = "savitzky_golay"
    window: PositiveFloat = 0.02
    order: Annotated[int, Field(ge=2, le=5)] = 2


class MeasurementCfg(Strict):
    """How a measured trial is read and put on the trial's time grid (ilc_pin/alignment.py,
    docs/measured-data.md). start: the log time [s] of the trial's t = 0, or `command_stamps`
    (the command's start as logged), `first_sample`, or `auto` (command stamps if the log has
    them, else the start found by matching measured and the learner's predicted motion).
    latency [s]: how much the log's samples lag the arm (a sample stamped t shows the arm at
    t - latency), known from the robot's or logger's documentation: the log is read at
    start + latency + t_k (docs/guide/measurement-timing.md: start is when the command
    began on the log's clock, latency a property of the logger; null: not known, read as
    0 and said once per session when a delay is found). estimate_delay:
    estimate the log's constant lag behind the command, within +-max_delay [s];
    compensate_delay: shift the data by it (only for a pure measurement delay; by default the
    learner sees the motion as it happened after the command's start). velocity: `measured`
    (the log's), `estimate` (from positions, by `differentiator`), `auto` (measured if the
    log has it). lowpass_hz: an optional zero-phase Butterworth low-pass of `lowpass_order`
    on the log before resampling (decimation to a coarser grid low-passes at 0.4 x the grid
    rate anyway)."""

    topic: str = "/joint_states"
    start: Union[Literal["auto", "command_stamps", "first_sample"], float] = "auto"
    latency: NonNegativeFloat | None = None
    estimate_delay: bool = True
    max_delay: NonNegativeFloat = 0.05
    compensate_delay: bool = False
    velocity: Literal["auto", "measured", "estimate"] = "auto"
    differentiator: DifferentiatorCfg = DifferentiatorCfg()
    lowpass_hz: PositiveFloat | None = None
    lowpass_order: Annotated[int, Field(ge=1, le=8)] = 2


class Config(Strict):
    """A whole experiment. See configs/ for examples and docs/guide/configuration.md for every
    field."""

    name: Annotated[str, PlainValidator(check_name)] | None = None
    description: str = ""
    robot: RobotCfg
    plant: PlantCfg = PlantCfg()
    time: TimeCfg
    reference: ReferenceCfg
    initial_state: InitialStateCfg = InitialStateCfg()
    output: OutputCfg = OutputCfg()
    feedback: FeedbackCfg = FeedbackCfg()
    channel: ChannelCfg = ChannelCfg()
    saturation: SaturationCfg | None = None
    safety: SafetyCfg = SafetyCfg()
    learning: LearningCfg = LearningCfg()
    conditions: ConditionsCfg | None = None
    stop: StopCfg = StopCfg()
    measurement: MeasurementCfg = MeasurementCfg()
    paper: PaperCfg | None = None
    overrides: list[str] = []
    """The `PATH=VALUE` overrides this config was made with (`ilc-pin run --set`, sweep
    members): a record only, the values above already include them."""
    chosen: dict[str, Any] | None = None
    """Written by ilc-pin into a run's config.yaml: what each `auto` or unset value became
    (q0, a task output's frame and axes, the PD gains; `Experiment.chosen`). A record
    only: a config that carries it runs as if it were absent; copy a value into its
    section to reuse it."""

    def resolved(self) -> dict[str, Any]:
        """The config with every default filled in, as plain data (written to config.yaml)."""
        return self.as_dict(mode="json")


# ---- loading and error messages -------------------------------------------------------

_format_loc = format_loc


def _fields_at(loc: tuple[Any, ...]) -> tuple[str, list[str]]:
    """Walk the schema along an error location; return (printable path, allowed keys)."""
    node: Any = Config
    path: list[Any] = []
    for part in loc:
        tagged = _tagged_member(node, part)
        if tagged is not None:  # a discriminated union's tag, e.g. 'circle' or law 1
            node = tagged
            continue
        node = _unwrap(node, part)
        if isinstance(part, str) and isinstance(node, type) and issubclass(node, Section) \
                and part in node.section_fields:
            path.append(part)
            node = node.section_fields[part].annotation
        elif isinstance(part, int):
            path.append(part)
            args = typing.get_args(node)
            node = args[0] if args else node
    node = _unwrap(node, None)
    keys = list(node.section_fields) if isinstance(node, type) and issubclass(node, Section) else []
    return _format_loc(tuple(path)), keys


_UNIONS = (Union, types.UnionType)


def _tagged_member(node: Any, tag: Any) -> Any:
    """The member of a discriminated union (on `type` or `law`) whose tag is `tag`, or None."""
    if typing.get_origin(node) is Annotated:
        node = typing.get_args(node)[0]
    if typing.get_origin(node) not in _UNIONS:
        return None
    for member in typing.get_args(node):
        if isinstance(member, type) and issubclass(member, Section) and any(
                key in member.section_fields and tag in typing.get_args(
                    member.section_fields[key].annotation) for key in ("type", "law")):
            return member
    return None


def _unwrap(node: Any, tag: Any) -> Any:
    """Strip Optional/Annotated/list; pick the union member matching a discriminator tag."""
    for _ in range(5):
        origin = typing.get_origin(node)
        if origin is Annotated:
            node = typing.get_args(node)[0]
        elif origin in _UNIONS:
            members = [a for a in typing.get_args(node) if a is not type(None)]
            models = [a for a in members if isinstance(a, type) and issubclass(a, Section)]
            match = [a for a in models if "type" in a.section_fields
                     and tag in typing.get_args(a.section_fields["type"].annotation)]
            node = match[0] if match else (models[0] if len(models) == 1 else members[0])
        elif origin is list and isinstance(tag, int):
            return node
        else:
            return node
    return node


def _cut(value: Any, limit: int = 80) -> str:
    """repr of a value, cut to about `limit` characters (a 1 MB string is not echoed)."""
    return cut(repr(value), limit)


def _describe(err: dict[str, Any]) -> str:
    loc = tuple(err["loc"])
    if err["type"] == "extra_forbidden":
        path, keys = _fields_at(loc[:-1])
        key = str(loc[-1])
        import difflib  # error messages only

        close = difflib.get_close_matches(key, keys, n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        where = f" in '{path}'" if loc[:-1] else ""
        return f"unknown key {_cut(key)}{where}{hint} Allowed keys: {', '.join(keys)}"
    path, _ = _fields_at(loc)
    if err["type"] in ("union_tag_not_found", "union_tag_invalid"):
        return _describe_tag(err, path)
    if err["type"] == "missing":
        return f"missing required key '{path}'"
    if err["type"] in ("finite_number",):
        return f"'{path}' must be a finite number, got {_cut(err.get('input'))}"
    got = err.get("input")
    shown = f" (got {_cut(got)})" if not isinstance(got, (dict, list)) else ""
    return f"'{path}': {err['msg']}{shown}"


def _describe_tag(err: dict[str, Any], path: str) -> str:
    """A missing or unknown `type` / `law` of a section: list the choices, suggest one."""
    key = str(err.get("ctx", {}).get("discriminator", "type")).strip("'")
    choices = _tag_choices(loc=tuple(err["loc"]), key=key)
    listed = ", ".join(map(repr, choices))
    field = f"{path}.{key}" if path != "(top level)" else key
    if err["type"] == "union_tag_not_found":
        return f"missing required key '{field}'; choose one of: {listed}"
    tag = err.get("ctx", {}).get("tag")
    by_text = {str(c): c for c in choices}
    import difflib

    close = difflib.get_close_matches(str(tag), list(by_text), n=1)
    hint = f"; did you mean {by_text[close[0]]!r}?" if close else ""
    return f"'{field}': unknown choice {_cut(tag, 40)}{hint} Choices: {listed}"


def _tag_choices(loc: tuple[Any, ...], key: str) -> list[Any]:
    """The tags of the discriminated union at `loc` (e.g. circle, ramp_step, cosine)."""
    node: Any = Config
    for part in loc:
        node = _unwrap(node, None)
        if isinstance(node, type) and issubclass(node, Section) and part in node.section_fields:
            node = node.section_fields[part].annotation
        elif isinstance(part, int):
            inner = _unwrap(node, None)
            args = typing.get_args(inner)
            node = args[0] if typing.get_origin(inner) is list and args else node
    if typing.get_origin(node) is Annotated:
        node = typing.get_args(node)[0]
    choices: list[Any] = []
    for member in typing.get_args(node):
        if isinstance(member, type) and issubclass(member, Section) and key in member.section_fields:
            choices += list(typing.get_args(member.section_fields[key].annotation))
    return choices


def parse_config(data: Any, base_dir: Path | None = None, source: str = "config") -> Config:
    """Validate plain data (as loaded from YAML) into a `Config`; relative URDF and .npy
    paths are made absolute against base_dir.

    Validation is strict (see `Strict`): booleans and strings are not numbers, floats are
    not integers, while a list still reads as a tuple and an integer as a float (so a
    resolved config loads again).
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a mapping of keys at the top level, got "
                          f"{type(data).__name__}")
    try:
        check_plain(data)
    except YamlError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    data = _with_robot_name(data)
    try:
        cfg = Config.validate(data)
    except SchemaError as exc:
        msgs = [_describe(e) for e in exc.problems()]
        raise ConfigError(f"{source}: invalid configuration:\n  - " + "\n  - ".join(msgs)) from None
    problem = _bool_for_int_choice(cfg, data, ())
    if problem:
        raise ConfigError(f"{source}: invalid configuration:\n  - {problem}")
    try:
        return _absolute_paths(cfg, base_dir) if base_dir is not None else cfg
    except OSError as exc:  # e.g. a file name component longer than 255 bytes
        name = str(exc.filename or "")
        raise ConfigError(f"{source}: the path {name[:80]!r}{'...' if len(name) > 80 else ''} "
                          f"cannot be used: {exc.strerror or exc}; shorten or fix it") from None


def _bool_for_int_choice(model: Any, raw: Any, loc: tuple[Any, ...]) -> str | None:
    """Validation takes `true` for `Literal[1, 2]` (True == 1, as in pydantic): find such a
    value, walking the validated model along its input data; a message naming its path,
    or None."""
    if isinstance(model, (list, tuple)) and isinstance(raw, list):
        for i, (m, r) in enumerate(zip(model, raw)):
            if (found := _bool_for_int_choice(m, r, loc + (i,))) is not None:
                return found
    if not (isinstance(model, Section) and isinstance(raw, dict)):
        return None
    for name, field in type(model).section_fields.items():
        value = raw.get(name)
        choices = _int_literals(field.annotation)
        if isinstance(value, bool) and choices:
            return (f"'{format_loc(loc + (name,))}' must be one of "
                    f"{', '.join(map(str, choices))}, not the boolean {str(value).lower()}")
        found = _bool_for_int_choice(getattr(model, name, None), value, loc + (name,))
        if found is not None:
            return found
    return None


def _absolute(path: str, base_dir: Path) -> str:
    p = Path(path).expanduser()
    return str(p if p.is_absolute() else (base_dir / p).resolve())


def _absolute_robot(robot: RobotCfg, base_dir: Path) -> RobotCfg:
    """A URDF path relative to the config file's folder made absolute. Anything else (a
    registry name, a URDF named inside example-robot-data) is left as written: the model
    layer resolves and checks it when the robot is loaded (`model/robot.py`)."""
    looks_like_path = robot.source.lower().endswith(".urdf") or "/" in robot.source
    if not looks_like_path or not (base_dir / Path(robot.source).expanduser()).exists():
        return robot
    return robot.replace(update={"source": _absolute(robot.source, base_dir)})


def _absolute_paths(cfg: Config, base_dir: Path) -> Config:
    update: dict[str, Any] = {"robot": _absolute_robot(cfg.robot, base_dir)}
    if cfg.plant.robot is not None:
        update["plant"] = cfg.plant.replace(
            update={"robot": _absolute_robot(cfg.plant.robot, base_dir)})
    ext = cfg.plant.external
    if ext is not None and cfg.plant.type == "external":
        plant = update.get("plant", cfg.plant)
        update["plant"] = plant.replace(update={"external": ext.replace(
            update={"cwd": _absolute(ext.cwd or ".", base_dir)})})
    if cfg.learning.initial_u_ff is not None:
        update["learning"] = cfg.learning.replace(
            update={"initial_u_ff": _absolute(cfg.learning.initial_u_ff, base_dir)})
    return cfg.replace(update=update)


def load_config(path: str | Path, overrides: Sequence[str] = ()) -> Config:
    """Read a YAML config file safely and validate it; `ConfigError` on any problem.

    overrides: `PATH=VALUE` strings (`feedback.Kp=[400, 400]`) set before validation and
    recorded in the config's `overrides` list (see `overrides.py`).
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file not found: {path}")
    try:
        data = read_yaml_file(path)
    except YamlError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    if overrides:
        data = with_overrides(data, overrides, str(path))
    cfg = parse_config(data, path.resolve().parent, str(path))
    if cfg.name is None:
        try:
            cfg = cfg.replace(update={"name": check_name(path.stem)})
        except ValueError as exc:
            raise ConfigError(f"{path}: the config has no 'name' and its file name cannot "
                              f"stand in for it ({exc}); set 'name:' in the config") from None
    return cfg


def with_overrides(data: Any, overrides: Sequence[str], source: str = "config") -> Any:
    """Config data with `PATH=VALUE` overrides applied and appended to its `overrides`."""
    from ilc_pin.config.overrides import apply_overrides, parse_override

    if not isinstance(data, dict):
        return data  # parse_config says what is wrong
    pairs = [parse_override(text) for text in overrides]
    try:
        data = apply_overrides(data, pairs, Config)
    except ConfigError as exc:
        raise ConfigError(f"{source}: --set {exc}") from None
    return data | {"overrides": list(data.get("overrides") or []) + list(overrides)}
