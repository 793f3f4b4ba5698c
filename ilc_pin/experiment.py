"""Config -> experiment: the learner's robot, the plant, reference, output map, feedback and
learning loop, built once. Shape checks that need the robot happen here, naming the field.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ilc_pin.model import gains, placement
from ilc_pin.model.build import build_robot, u_limit
from ilc_pin.model.gains import gain_matrix, vector
from ilc_pin.sim.channel import (Channel, check_channel, gravity_removed, learner_servo,
                                 plant_servo, without_gravity)
from ilc_pin.sim.conditions import build_conditions
from ilc_pin.config.sections import (Config, Gain, GradientCfg, ModelFreeCfg, NormOptimalCfg,
                                     RedundancyCfg, SecondOrderServoCfg, UpdateCfg)
from ilc_pin.errors import ConfigError, LinearizationError
from ilc_pin.sim.feedback import PD, Feedback, NoFeedback, TaskPD, VelocityDamping
from ilc_pin.learning import ConstantGain, LawUpdate, LearnerModel, Pseudoinverse, SteepestDescent
from ilc_pin.learning.base import Update
from ilc_pin.learning.laws import Law1, Law2
from ilc_pin.learning.norm_optimal import NormOptimal, predicted_trial
from ilc_pin.learning.prediction import model_runner
from ilc_pin.learning.qfilter import QFilter
from ilc_pin.store.linearization_cache import LinearizationCache, cache_key
from ilc_pin.loop import LearningLoop, Phase, StopRule
from ilc_pin.model.outputs import AngleOutput, JointOutput, OutputMap
from ilc_pin.model.placement import Placement
from ilc_pin.sim.plant import KinematicPlant, Plant, TorquePlant
from ilc_pin.model.reference import Circle, Cosine, RampStep, Reference
from ilc_pin.model.robot import Robot
from ilc_pin.trial import Trial
from ilc_pin.sim.rollout import TrialRunner

log = logging.getLogger(__name__)


@dataclass
class Experiment:
    """All parts of one learning experiment, built from a `Config`."""

    config: Config
    robot: Robot
    plant: Plant
    output: OutputMap
    reference: Reference
    feedback: Feedback
    runner: TrialRunner
    loop: LearningLoop
    learner: LearnerModel | None = None
    channel: Channel = Channel("torque")

    @property
    def resolved_config(self) -> dict[str, Any]:
        """The config with every default filled in (`Config.resolved`) and, under `chosen`,
        what each `auto` or unset value of it became: written to a run's config.yaml."""
        return {**self.config.resolved(), "chosen": self.chosen()}

    def chosen(self) -> dict[str, Any]:
        """The values the experiment chose where the config says `auto` or leaves a value
        unset: the start q0 [rad], the traced frame and axes of a task output, the PD
        gains (a diagonal as its values, else the full matrix)."""
        nv = len(self.runner.q0)
        out: dict[str, Any] = {"q0": _plain(self.runner.q0)}
        if hasattr(self.output, "frame"):
            out["output"] = {"frame": self.output.frame,
                             "axes": ["xyz"[a] for a in self.output.axes]}
        K = getattr(self.feedback, "K", None)
        if K is not None and K.shape[1] == 2 * K.shape[0]:
            m = K.shape[0]
            out["feedback"] = {"Kp": _matrix(K[:, :m]), "Kv": _matrix(K[:, m:])}
        elif K is not None and K.shape == (nv, nv):
            out["feedback"] = {"Kv": _matrix(-K)}
        return out


def _plain(a: np.ndarray) -> list[float]:
    return [float(f"{x:.12g}") for x in np.asarray(a, float).ravel()]


def _matrix(K: np.ndarray) -> list[float] | list[list[float]]:
    """A gain as the config writes it: its diagonal when it is diagonal, else its rows."""
    if np.array_equal(K, np.diag(np.diag(K))):
        return _plain(np.diag(K))
    return [_plain(row) for row in K]


def build_output(cfg: Config, robot: Robot, theta0: np.ndarray | None = None) -> OutputMap:
    """theta0: the start joint angles (nv,), around which continuous angles are read."""
    if cfg.output.type == "joint":
        if not robot.euclidean:
            return AngleOutput(robot, np.zeros(robot.nv) if theta0 is None else theta0)
        return JointOutput(robot.nv)
    from ilc_pin.model.task import build_task_output  # task space lives in its own module

    return build_task_output(cfg, robot)


def build_reference(cfg: Config, start: np.ndarray, m: int,
                    placed: Placement | None = None) -> Reference:
    ref = cfg.reference
    if ref.type == "robot_circle":
        assert placed is not None
        return Circle(start, placed.amplitude, ref.omega, placed.axes)
    if ref.start is not None:
        start = vector(ref.start, m, "reference.start")
    if ref.type == "circle":
        for a in ref.axes:
            if not 0 <= a < m:
                raise ConfigError(f"'reference.axes': {list(ref.axes)} must index the {m} "
                                  f"output coordinates (0..{m - 1})")
        if ref.axes[0] == ref.axes[1]:
            raise ConfigError("'reference.axes': the two axes must differ")
        return Circle(start, ref.amplitude, ref.omega, tuple(ref.axes),
                      cfg.time.T if ref.at_rest else None)
    if ref.type == "ramp_step":
        return RampStep(start, vector(ref.v_before, m, "reference.v_before"),
                        vector(ref.v_after, m, "reference.v_after"), ref.t_step)
    return Cosine(start, vector(ref.amplitude, m, "reference.amplitude"), ref.omega)


def build_feedback(cfg: Config, nv: int, output: OutputMap, q0: np.ndarray,
                   robot: Robot | None = None, r: np.ndarray | None = None) -> Feedback:
    """r: the reference samples (N+1, 2m), which auto joint gains are made stable along."""
    fb, m = cfg.feedback, output.m
    if fb.type == "none":
        return NoFeedback(nv)
    if "auto" in (fb.Kp, fb.Kv, fb.Kd, fb.Kn):
        fb = fb.replace(update=_auto_gains(cfg, robot, output, q0, r))
    if fb.type == "task_pd":
        if cfg.output.type != "task":
            raise ConfigError("feedback type 'task_pd' needs a task-space output "
                              "(output.type: task); use 'pd' in joint space")
        Kd = np.zeros((nv, nv)) if fb.Kd is None else gain_matrix(fb.Kd, nv, nv, "feedback.Kd")
        Kn = None if fb.Kn is None else gain_matrix(fb.Kn, nv, nv, "feedback.Kn")
        return TaskPD(output, gain_matrix(fb.Kp, m, m, "feedback.Kp"),
                      gain_matrix(fb.Kv, m, m, "feedback.Kv"), Kd, Kn, q0.copy())
    if fb.Kd is not None or fb.Kn is not None:
        raise ConfigError(f"'feedback': Kd and Kn belong to type 'task_pd', not '{fb.type}'")
    if fb.type == "pd":
        return PD(gain_matrix(fb.Kp, nv, m, "feedback.Kp"), gain_matrix(fb.Kv, nv, m, "feedback.Kv"))
    return VelocityDamping(gain_matrix(fb.Kv, nv, nv, "feedback.Kv"))


def _auto_gains(cfg: Config, robot: Robot | None, output: OutputMap, q0: np.ndarray,
                r: np.ndarray | None = None) -> dict[str, Any]:
    """The `auto` feedback gains of gains.py, as plain matrices (only those set to auto)."""
    fb = cfg.feedback
    if robot is None or cfg.plant.type not in ("torque", "franka"):
        raise ConfigError("'feedback': auto gains need the torque plant (plant.type: torque) "
                          "or a Franka arm (plant.type: franka, gains from the learner's model); "
                          "give the gains as numbers for the kinematic model")
    w = gains.bandwidth(cfg.time.dt, fb.bandwidth_hz)
    if fb.type == "task_pd":
        J = output.G_all(q0[None], np.zeros((1, robot.nv)))[0, :output.m, :robot.nv]
        try:
            auto = gains.task_pd(robot, J, q0, w)
        except np.linalg.LinAlgError:
            raise ConfigError("'feedback': auto task-space gains need a non-singular task "
                              "Jacobian at q0; move 'initial_state.q0' or track fewer axes") from None
        if robot.nv <= output.m:
            auto["Kn"] = np.zeros((robot.nv, robot.nv))  # no null space
    elif cfg.output.type == "task":
        raise ConfigError(f"'feedback': auto gains for type '{fb.type}' are joint-space gains; "
                          "use type 'task_pd' with a task-space output")
    else:
        zeta = 1.0
        if r is not None and fb.bandwidth_hz is None:
            step = max(1, len(r) // 50)
            q_ref = robot.configuration(r[::step, :robot.nv])
            w, zeta = gains.along_reference(robot, q0, q_ref, w, cfg.time.dt)
        Kp, Kv = gains.joint_pd(robot, q0, w, zeta)
        auto = {"Kp": Kp, "Kv": Kv, "Kd": None, "Kn": None}
    return {k: auto[k].tolist() for k in ("Kp", "Kv", "Kd", "Kn")
            if getattr(fb, k) == "auto" and auto[k] is not None}


def _auto_weights(cfg: Config, learner: LearnerModel, q0: np.ndarray,
                  u: NormOptimalCfg) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The `auto` norm-optimal Q and R of gains.py (None where given as numbers)."""
    w = gains.bandwidth(cfg.time.dt, cfg.feedback.bandwidth_hz)
    m, nv = learner.output.m, learner.nv
    Q = gains.norm_optimal_Q(m, w) if u.Q == "auto" else None
    if u.R != "auto":
        return Q, None
    from ilc_pin.learning.linearization import Linearizer

    robot = learner.robot
    u0 = np.zeros(nv) if robot is None else robot.n(q0, np.zeros(nv))
    lin = Linearizer(learner).along(np.array([q0, q0]), np.zeros((2, nv)), u0[None])
    G0 = gains.static_gain(lin.A[0], lin.B[0], lin.C[0][:m])
    G0_q = gains.static_gain(lin.A[0], lin.B[0], np.eye(2 * nv)[:nv])
    Q_p = (gains.norm_optimal_Q(m, w) if Q is None else Q)[:m, :m]
    return Q, gains.norm_optimal_R(G0, G0_q, Q_p, lin.C[0][:m, :nv])


#: Exact updates `linearize: prediction` learns on the learner's own model before it
#: predicts the trial it linearizes along (config `model_updates`): the first trial's
#: linearization alone learns slowly where the motion moves far from it (measured in
#: docs/guide/learning.md, "Where it linearises").
MODEL_UPDATES = 2


def _gradient(u: GradientCfg, path: str, learner: LearnerModel, cfg: Config | None,
              freeze: Callable[[Any, str, int], None] | None) -> Update:
    """Gradient ILC with the model's adjoint (learning/gradient.py)."""
    from ilc_pin.learning.gradient import AdjointGradient

    if u.Q == "auto":
        if cfg is None:
            raise ConfigError(f"'{path}.Q': auto weights need the experiment's config")
        Q = gains.norm_optimal_Q(learner.output.m, gains.bandwidth(cfg.time.dt,
                                                                   cfg.feedback.bandwidth_hz))
    else:
        Q = weight(u.Q, learner.output.ny, f"{path}.Q", definite=False)
    update = AdjointGradient(learner, Q, u.step)
    if u.linearize == "prediction":
        if freeze is None:
            raise ConfigError(f"'{path}.linearize': prediction needs the experiment's trial "
                              "runner; build the update with build_experiment")
        freeze(update, path, 0)
    return update


def _model_free(u: ModelFreeCfg, path: str, learner: LearnerModel) -> Update:
    """Model-free gradient ILC (learning/model_free.py): the probe's scale S per joint."""
    from ilc_pin.learning.model_free import ModelFreeGradient

    nv, m = learner.nv, learner.output.m
    if not isinstance(learner.output, (JointOutput, AngleOutput)) or m != nv:
        raise ConfigError(f"'{path}': model_free_gradient plays each joint's time-reversed "
                          "error into that joint's input, so it needs a joint-space output "
                          f"(output.type: joint, {nv} outputs for {nv} joints); here the "
                          f"output has {m} coordinates. Use output.type: joint, or a "
                          "model-based law (norm_optimal, gradient) for task-space outputs")
    if u.probe_scale != "auto":
        scale = _per_joint(u.probe_scale, nv, f"{path}.probe_scale")
    elif learner.input_gain is not None:  # position channel: the signal is a joint offset
        scale = np.ones(nv)
    else:
        K = getattr(learner.feedback, "K", None)
        if K is None or K.shape != (nv, 2 * m) or not np.all(np.diag(K[:, :m]) > 0):
            raise ConfigError(f"'{path}.probe_scale': auto takes the joint PD feedback's Kp "
                              "(feedback.type: pd with Kp > 0) on the torque channel; this "
                              "config has none, so give probe_scale [N m/rad], a number or "
                              "one per joint (about the joint stiffness, so that a probe moves "
                              "each joint by about its error)")
        scale = np.diag(K[:, :m]).copy()
    weights = _per_joint(u.weights, m, f"{path}.weights")
    return ModelFreeGradient(scale, weights, u.step, u.baseline)


def _per_joint(value: float | list[float], n: int, path: str) -> np.ndarray:
    """One number for every joint, or one per joint (n values), as an array (n,)."""
    return np.full(n, float(value)) if isinstance(value, (int, float)) else vector(value, n, path)


def _constrained(u: NormOptimalCfg, path: str, learner: LearnerModel, Q: np.ndarray,
                 R: np.ndarray, S: np.ndarray, robot: Robot | None,
                 reference: np.ndarray | None) -> NormOptimal:
    """Constrained norm-optimal ILC (learning/constrained.py), its bounds checked against
    the reference (joint-space outputs)."""
    from ilc_pin.learning.constrained import ConstrainedNormOptimal
    from ilc_pin.learning.constraints import added_torque, build_bounds, check_reference

    where = f"{path}.constraints"
    if robot is None:
        raise ConfigError(f"'{where}': constraints need the experiment's robot (its URDF "
                          "limits); build the update with build_experiment")
    if u.solver != "riccati":
        raise ConfigError(f"'{path}.solver': constraints solve a sparse QP; use solver: riccati "
                          f"(the unconstrained part), not {u.solver}")
    bounds = build_bounds(u.constraints, where, robot, learner.nv)  # type: ignore[arg-type]
    added = added_torque(u.constraints, learner, robot)  # type: ignore[arg-type]
    if reference is not None and isinstance(learner.output, (JointOutput, AngleOutput)):
        check_reference(bounds, where, learner, reference, robot.joint_names, added)
    update = ConstrainedNormOptimal(learner, Q, R, S, bounds)
    update.model_passes = u.constraints.model_passes  # type: ignore[union-attr]
    update.added = added
    return update


def build_update(u: UpdateCfg | NormOptimalCfg | GradientCfg | ModelFreeCfg, path: str, learner: LearnerModel,
                 boundary: str, q0: np.ndarray, cfg: Config | None = None,
                 freeze: Callable[[NormOptimal, str, int], None] | None = None,
                 robot: Robot | None = None, reference: np.ndarray | None = None) -> Update:
    """freeze(update, path): linearizes a `linearize: prediction` update once; robot: the
    URDF whose limits `constraints` default to; reference: its samples (N+1, 2m), which
    the constraints are checked against."""
    nv, ny = learner.nv, learner.output.ny
    if isinstance(u, ModelFreeCfg):
        return _model_free(u, path, learner)
    if isinstance(u, GradientCfg):
        return _gradient(u, path, learner, cfg, freeze)
    if isinstance(u, NormOptimalCfg):
        if u.linearize == "prediction" and freeze is None:
            raise ConfigError(f"'{path}.linearize': prediction needs the experiment's trial "
                              "runner; build the update with build_experiment")
        Q_auto, R_auto = (None, None) if cfg is None else _auto_weights(cfg, learner, q0, u)
        Q = Q_auto if Q_auto is not None else u.Q
        R = R_auto if R_auto is not None else u.R
        if isinstance(Q, str) or isinstance(R, str):
            raise ConfigError(f"'{path}': auto weights need the experiment's config")
        Q_, R_ = weight(Q, ny, f"{path}.Q", definite=False), weight(R, nv, f"{path}.R", definite=True)
        S_ = weight(u.S, nv, f"{path}.S", definite=False)
        if u.constraints is not None:
            update: NormOptimal = _constrained(u, path, learner, Q_, R_, S_, robot, reference)
        else:
            update = NormOptimal(learner, Q_, R_, S_, u.solver)
        if u.linearize == "prediction":
            freeze(update, path, MODEL_UPDATES if u.model_updates is None  # type: ignore[misc]
                   else u.model_updates)
        elif u.model_updates is not None:
            raise ConfigError(f"'{path}.model_updates': applies to 'linearize: prediction' "
                              f"only (here linearize: {u.linearize}); remove it or set "
                              "linearize: prediction")
        return update
    law = Law1(boundary) if u.law == 1 else Law2()
    if u.operator == "a":
        op: Any = Pseudoinverse(learner, u.constant_inertia, u.damping)
    elif u.operator == "b":
        if u.L is not None:
            L = gain_matrix(u.L, nv, 2 * nv, f"{path}.L")
        elif u.inertia_scaled is not None:
            M0 = learner.B2_all(q0[None])[0]
            M0 = np.linalg.inv(M0)  # B2 = M^-1 (or I for the kinematic model)
            s = u.inertia_scaled
            L = (s.beta / learner.dt) * np.hstack([s.ratio * M0, M0])
        else:
            L = np.hstack([gain_matrix(u.Lp, nv, nv, f"{path}.Lp"),
                           gain_matrix(u.Lv, nv, nv, f"{path}.Lv")])
        op = ConstantGain(learner, L, u.damping)
    else:
        op = SteepestDescent(learner, gain_matrix(u.Q, ny, ny, f"{path}.Q"))
    return LawUpdate(law, op)


def weight(value: Gain, n: int, path: str, definite: bool) -> np.ndarray:
    """A symmetric weight matrix, shape (n, n): positive definite or semidefinite."""
    W = gain_matrix(value, n, n, path)
    tol = 1e-12 * max(1.0, np.abs(W).max())
    if not np.allclose(W, W.T, rtol=0.0, atol=tol):
        raise ConfigError(f"'{path}': a weight matrix must be symmetric, got {value!r}")
    low = float(np.linalg.eigvalsh(W).min())
    if low < -tol or (definite and low <= 0.0):
        kind = "positive definite" if definite else "positive semidefinite"
        raise ConfigError(f"'{path}': must be {kind}; its smallest eigenvalue is {low:.3g}")
    return W


def build_q_filter(cfg: Config) -> QFilter | None:
    qf = cfg.learning.q_filter
    if qf is None:
        return None
    try:
        q_filter = QFilter(qf.cutoff_hz, qf.order, cfg.time.dt)
    except ValueError as exc:
        raise ConfigError(f"'learning.q_filter.cutoff_hz': {exc}") from None
    if cfg.time.N < q_filter.min_samples:
        raise ConfigError(f"'learning.q_filter': N = {cfg.time.N} samples is too short for "
                          f"order {qf.order} (needs {q_filter.min_samples}); lower the order")
    return q_filter


def build_redundancy(r: RedundancyCfg, path: str, learner: LearnerModel) -> Update:
    """The gradient-projection term of eq. 16 (task-space outputs of redundant arms only)."""
    from ilc_pin.learning.redundancy import GradientProjection, build_criterion
    from ilc_pin.model.task import TaskOutput

    output = learner.output
    if not isinstance(output, TaskOutput):
        raise ConfigError(f"'{path}': redundancy resolution needs a task-space output "
                          "(output.type: task)")
    if learner.nv <= output.m:
        raise ConfigError(f"'{path}': the arm is not redundant: {learner.nv} joints for "
                          f"{output.m} task coordinates leave no null space to optimise in; "
                          "remove 'redundancy' or track fewer task axes")
    return GradientProjection(learner, build_criterion(r.criteria, output), r.alpha)


def build_phases(cfg: Config, learner: LearnerModel, q0: np.ndarray,
                 freeze: Callable[[NormOptimal, str, int], None] | None = None,
                 robot: Robot | None = None, reference: np.ndarray | None = None
                 ) -> list[Phase]:
    lc = cfg.learning
    base = [build_update(u, f"learning.updates[{i}]", learner, lc.law1_boundary, q0, cfg,
                         freeze, robot, reference)
            for i, u in enumerate(lc.updates)]
    if lc.redundancy is not None:
        base.append(build_redundancy(lc.redundancy, "learning.redundancy", learner))
    if not lc.phases:
        return [Phase("tracking", base)]
    phases = []
    for j, p in enumerate(lc.phases):
        ups = base if p.updates is None else [
            build_update(u, f"learning.phases[{j}].updates[{i}]", learner, lc.law1_boundary,
                         q0, cfg, freeze, robot, reference)
            for i, u in enumerate(p.updates)]
        if p.redundancy is not None:
            ups = list(ups) + [build_redundancy(p.redundancy, f"learning.phases[{j}].redundancy",
                                                learner)]
        phases.append(Phase(p.name, ups, p.iterations))
    for j, p in enumerate(phases):
        if sum(type(u).__name__ == "ModelFreeGradient" for u in p.updates) > 1:
            raise ConfigError(f"'learning' (phase '{p.name}'): at most one model_free_gradient "
                              "update per phase (each plays its own probe trials); remove "
                              "the others")
    names = [p.name for p in phases]
    if len(set(names)) != len(names):
        raise ConfigError(f"'learning.phases': names must be unique, got {names}")
    return phases


#: Most RK4 sub-steps per sample `substeps: auto` takes: beyond it a trial costs minutes
#: per sample and the friction is not a robot's (dt lambda_max > 1000).
MAX_SUBSTEPS = 1000


def plant_substeps(cfg: Config, robot: Robot, q0: np.ndarray | None) -> tuple[int, str]:
    """(RK4 steps per sample, a note for the user, "" when 1) for `robot` as a plant."""
    sub = cfg.plant.substeps
    if sub != "auto":
        return int(sub), ""
    n, stiff = gains.substeps(robot, robot.neutral() if q0 is None else q0, cfg.time.dt)
    if n > MAX_SUBSTEPS:
        raise ConfigError(
            f"'plant.substeps': the joint friction of '{robot.name}' is so stiff at dt = "
            f"{cfg.time.dt:g} s (dt lambda_max = {stiff:.3g}) that the plant would take {n:.3g} "
            f"RK4 sub-steps per sample (at most {MAX_SUBSTEPS}); lower the damping "
            "(robot.damping or the URDF's <dynamics damping>), shorten dt, or set "
            "plant.substeps yourself")
    note = "" if n == 1 else (
        f"the URDF joint friction of '{robot.name}' is stiff at dt = {cfg.time.dt:g} s "
        f"(dt lambda_max = {stiff:.3g} > 1): the plant takes {n} RK4 sub-steps per sample")
    return n, note


def build_plant(cfg: Config, nv: int, q0: np.ndarray | None = None) -> Plant:
    if cfg.plant.type == "kinematic":
        D = gain_matrix(cfg.plant.damping, nv, nv, "plant.damping")
        if np.count_nonzero(D - np.diag(np.diag(D))):
            raise ConfigError("'plant.damping': the kinematic plant takes a diagonal D")
        return KinematicPlant(nv, cfg.time.dt, np.diag(D))
    servo = cfg.plant.servo or cfg.channel.servo
    if isinstance(servo, SecondOrderServoCfg):  # an ideal servo: q_ddot is its output
        return KinematicPlant(nv, cfg.time.dt, np.zeros(nv))
    robot_cfg = cfg.plant.robot or cfg.robot
    if gravity_removed(cfg, servo):  # the robot adds its own gravity model: none is left
        robot_cfg = without_gravity(robot_cfg)
    plant_robot = build_robot(robot_cfg,  # its own model, never shared
                              "plant.robot" if cfg.plant.robot else "robot")
    if plant_robot.nv != nv:
        raise ConfigError(f"'plant.robot' has {plant_robot.nv} joints but the learner's robot "
                          f"has {nv}; they must match")
    n, note = plant_substeps(cfg, plant_robot, q0)
    if note:
        log.info("%s", note)
    plant = TorquePlant(plant_robot, cfg.time.dt, n)
    plant.note = note  # type: ignore[attr-defined]
    return plant


def learner_robot(cfg: Config, robot: Robot) -> Robot | None:
    """The robot model the learner linearises: None for a kinematic plant or an ideal
    servo; without gravity when the robot compensates it (`channel.py`)."""
    if cfg.plant.type == "kinematic" or isinstance(cfg.channel.servo, SecondOrderServoCfg):
        return None
    if gravity_removed(cfg, cfg.channel.servo):
        return build_robot(without_gravity(cfg.robot))
    return robot


def initial_u_ff(cfg: Config, N: int, nv: int) -> np.ndarray | None:
    if cfg.learning.initial_u_ff is None:
        return None
    from ilc_pin.io.npy import read_numeric_npy

    return read_numeric_npy(Path(cfg.learning.initial_u_ff), (N, nv), "learning.initial_u_ff")


def build_experiment(cfg: Config, cache: LinearizationCache | None = None,
                     u_ff0: np.ndarray | None = None, rehearse: bool = True) -> Experiment:
    """Build every part of the experiment; raises ConfigError/RobotError on bad input.
    cache: where `linearize: prediction` updates read their frozen linearization (and
    leave the ones they computed to be written; `linearization_cache.py`); u_ff0: the
    first trial's feedforward (N, nv) when it is not `learning.initial_u_ff` (a session
    seeded from a run): the loop starts from it and the frozen linearizations are
    predicted from it; rehearse: let constrained updates rehearse on the prediction of
    trial 0 (`ConstrainedNormOptimal.rehearse`), which serves the first update only."""
    robot = build_robot(cfg.robot)
    nv = robot.nv
    placed = place(cfg, robot)
    theta0 = _initial_angles(cfg, robot) if placed is None or cfg.initial_state.q0 else \
        placed.theta0
    q0 = robot.configuration(theta0)
    output = build_output(cfg, robot, theta0)
    start = theta0.copy() if cfg.output.type == "joint" else output.measure(
        q0, np.zeros(nv))[:output.m]
    reference = build_reference(cfg, start, output.m, placed)
    t = np.arange(cfg.time.N + 1) * cfg.time.dt
    r = reference.sample(t)
    if cfg.output.type == "task":
        from ilc_pin.model.task import check_workspace

        check_workspace(output, r)  # type: ignore[arg-type]
        output.set_start(q0)  # type: ignore[attr-defined]
    if cfg.output.type == "joint" and not np.allclose(r[0, :nv], theta0):
        raise ConfigError(f"'initial_state.q0' {theta0.tolist()} differs from the reference "
                          f"start {r[0, :nv].tolist()}; omit one of them")
    v0 = (output.initial_velocity(q0, r[0, output.m:])
          if cfg.initial_state.velocity == "on_reference" else np.zeros(nv))
    check_channel(cfg)
    if cfg.plant.type == "kinematic" and not robot.euclidean:
        raise ConfigError(f"'plant.type': the kinematic plant steps q + dT v and needs "
                          f"revolute or prismatic joints; '{robot.name}' has continuous "
                          "joints (nq > nv); use plant.type: torque")
    plant = build_plant(cfg, nv, q0)
    feedback = build_feedback(cfg, nv, output, q0, robot, r)
    servo, true_servo = learner_servo(cfg, nv), plant_servo(cfg, nv)
    limit = u_limit(cfg, robot)
    model = learner_robot(cfg, robot)
    learner = LearnerModel(model, output, cfg.time.dt, nv,
                           servo.feedback() if servo else feedback, limit,
                           plant_substeps(cfg, model, q0)[0] if model is not None else 1,
                           servo.P if servo else None)
    conditions = (build_conditions(cfg.conditions, robot.nq, nv, t) if cfg.conditions
                  else None)
    runner = TrialRunner(plant, output, true_servo.feedback() if true_servo else feedback,
                         t, r, q0, v0, limit, cfg.stop.state_limit, conditions,
                         input_gain=true_servo.P if true_servo else None)
    if cfg.plant.type == "mujoco":  # MuJoCo plays the trials; `plant` is its Pinocchio twin
        from ilc_pin.sim.mujoco_plant import build_mujoco_runner

        runner = build_mujoco_runner(cfg, runner)  # type: ignore[assignment]
    s = cfg.stop
    if u_ff0 is None:
        u_ff0 = initial_u_ff(cfg, cfg.time.N, nv)
    elif np.shape(u_ff0) != (cfg.time.N, nv):
        raise ConfigError(f"the first trial's feedforward has shape {np.shape(u_ff0)}, the "
                          f"config needs ({cfg.time.N}, {nv})")
    freeze = _freezer(cfg, learner, runner, rehearse, np.zeros((cfg.time.N, nv)) if u_ff0 is None
                      else u_ff0, cache)
    phases = build_phases(cfg, learner, q0, freeze, robot, r)
    for phase in phases:  # constrained updates check their step on the learner's model
        for update in phase.updates:
            if hasattr(update, "use_model"):
                update.use_model(model_runner(learner, runner, cfg.stop.state_limit))
    loop = LearningLoop(runner, phases,
                        StopRule(s.tolerance, s.max_iterations, s.patience, s.min_improvement,
                                 s.J_factor),
                        u_ff0,
                        getattr(output, "summary_extras", None), build_q_filter(cfg),
                        trial_values=getattr(output, "trial_values", None))
    return Experiment(cfg, robot, plant, output, reference, feedback, runner, loop, learner,
                      Channel.from_config(cfg.channel))


def _freezer(cfg: Config, learner: LearnerModel, runner: TrialRunner, rehearse: bool,
             u_ff0: np.ndarray,
             cache: LinearizationCache | None) -> Callable[[NormOptimal, str, int], None]:
    """freeze(update, path, model_updates): linearize along the learner's predicted trial
    with u_ff0 after `model_updates` exact updates on its own model (the prediction of the
    first trial, for 0, is computed once for every update), or read it from `cache`; with
    `rehearse`, a constrained update then rehearses on the prediction of the first trial."""
    first = functools.cache(lambda: predicted_trial(learner, runner, u_ff0,
                                                    cfg.stop.state_limit))

    def predict(update: NormOptimal, n: int) -> Trial:
        if n == 0:
            return first()
        exact = NormOptimal(learner, update.Q, update.R, update.S, update.solver)
        return predicted_trial(learner, runner, u_ff0, cfg.stop.state_limit, exact, n)

    def freeze(update: NormOptimal, path: str, model_updates: int = 0) -> None:
        key = None if cache is None else cache_key(cfg.resolved(), path, learner, u_ff0)
        stored = None if cache is None else cache.get(key)  # type: ignore[arg-type]
        if stored is not None:
            update.freeze(*stored)
        else:
            try:
                update.freeze(update.linearize(predict(update, model_updates)))
            except LinearizationError as exc:  # trial 0 runs; the loop stops at the update
                log.warning("%s: %s", path, exc)
                update.cannot_freeze(str(exc))
                return
            if cache is not None:
                cache.put(key, update.frozen, update.gains)  # type: ignore[arg-type]
        rehearsal = getattr(update, "rehearse", None)  # constrained: warm its first update
        if rehearse and rehearsal is not None:
            rehearsal(first())
    return freeze


def place(cfg: Config, robot: Robot) -> Placement | None:
    """The robot-relative circle of `reference.type: robot_circle` (placement.py)."""
    ref = cfg.reference
    if ref.type != "robot_circle":
        return None
    if cfg.output.type == "joint":
        if robot.nv < 2:
            raise ConfigError("'reference': a robot_circle in joint space needs two joints; "
                              f"'{robot.name}' has {robot.nv}")
        return placement.joint_circle(robot, ref.fraction)
    from ilc_pin.model.task import task_frame_and_axes

    frame, axes = task_frame_and_axes(cfg, robot)
    if len(axes) < 2:
        raise ConfigError(f"'reference': a robot_circle needs two task axes; frame '{frame}' "
                          f"moves along {len(axes)}")
    return _clear_task_circle(cfg, robot, frame, axes)


#: Start postures tried for a task-space robot_circle before it is refused.
PLACEMENT_TRIES = 8


def _clear_task_circle(cfg: Config, robot: Robot, frame: str, axes: list[int]) -> Placement:
    """The task circle from the most manipulable start posture whose whole circle the arm
    can follow without coming near a singular posture (manipulability above 1.5 times the
    output's singular_threshold times the start's: the run's own stop rule, with a margin
    for the learning trials' deviation from the reference); else the next posture,
    up to PLACEMENT_TRIES; else a ConfigError saying where the best one failed."""
    from ilc_pin.model.task import least_manipulable

    t = np.arange(cfg.time.N + 1) * cfg.time.dt
    worst: tuple[float, int, int] | None = None
    for i, theta0 in enumerate(placement.task_starts(robot, frame, axes)[:PLACEMENT_TRIES]):
        placed = placement.task_circle(robot, frame, axes, cfg.reference.fraction, theta0)
        q0 = robot.configuration(theta0)
        output = build_output(cfg, robot, theta0)
        start = output.measure(q0, np.zeros(robot.nv))[:output.m]
        r = build_reference(cfg, start, output.m, placed).sample(t)
        k, ratio, miss = least_manipulable(output, r, q0, cfg.time.dt)  # type: ignore[arg-type]
        if ratio > 1.5 * output.singular_threshold and miss < 1e-3 * placed.amplitude:
            if i:
                log.info("task circle: start posture %d of %d keeps the arm clear of "
                         "singular postures", i + 1, PLACEMENT_TRIES)
            return placed
        if worst is None or ratio > worst[0]:
            worst = (ratio, k, i)
    assert worst is not None
    raise ConfigError(
        f"'reference': the task circle of radius {placed.amplitude:.3g} m passes near a "
        f"singular posture of '{robot.name}' from each of the {PLACEMENT_TRIES} most "
        f"manipulable start postures (at best, manipulability falls to {worst[0]:.2g} of the "
        f"start's at t = {worst[1] * cfg.time.dt:.3g} s, or the arm cannot follow it); "
        "lower 'reference.fraction', track fewer axes ('output.axes') or give "
        "'initial_state.q0'")


def _initial_angles(cfg: Config, robot: Robot) -> np.ndarray:
    """The start joint angles theta0, shape (nv,) [rad or m]: q0 and joint references are
    joint angles, one per degree of freedom, also for continuous joints (nq > nv)."""
    if cfg.initial_state.q0 is not None:
        return joint_angles(cfg.initial_state.q0, robot, "initial_state.q0")
    if cfg.output.type == "joint":
        if cfg.reference.start is None:
            raise ConfigError("joint-space reference needs a start: give 'reference.start' or "
                              "'initial_state.q0'")
        return joint_angles(cfg.reference.start, robot, "reference.start")
    return robot.angles(robot.neutral())


def joint_angles(value: list[float], robot: Robot, path: str) -> np.ndarray:
    """nv joint angles from a config field; the message explains continuous joints."""
    if len(value) != robot.nv and len(value) == robot.nq:
        raise ConfigError(
            f"'{path}': expected {robot.nv} joint angles, got {robot.nq} values; '{robot.name}' "
            f"has continuous joints whose configuration is (cos, sin) ({robot.nq} numbers), but "
            f"configs give one angle per joint [rad] ({', '.join(robot.joint_names)})")
    return vector(value, robot.nv, path)
