"""MuJoCo as the plant: a trial source that plays the command on the URDF compiled into
MuJoCo (`mujoco_model.py`) and returns the same `Trial` record as the Pinocchio plant.

Physics runs at its own timestep dT / substeps (default 1 ms, 1 kHz) with the configured
integrator (default RK4: MuJoCo's explicit 4th-order Runge-Kutta). The robot's own
controller (the feedback law, or the joint servo of the position channel) runs at its own
rate (default the physics rate), its torque held between updates (`qfrc_applied`, a
digital controller); the learned command is held over each learning sample (zero-order
hold).
The reference the controller tracks is interpolated linearly between learning samples.

What the learner's model may lack: joint armature, Coulomb friction (`frictionloss`),
damping other than the URDF's, sensor noise (Gaussian, drawn per physics step from
(seed, trial index), seen by the robot's feedback and recorded), and everything
`conditions:` describes (applied as on the Pinocchio plant).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ilc_pin.sim.channel import gravity_removed
from ilc_pin.sim.conditions import Conditions, _per_joint
from ilc_pin.config.sections import Config, MujocoCfg, SecondOrderServoCfg
from ilc_pin.errors import ConfigError
from ilc_pin.sim.feedback import Feedback, NoFeedback
from ilc_pin.sim.mujoco_model import MujocoArm, compile_arm
from ilc_pin.model.outputs import OutputMap
from ilc_pin.sim.rollout import CHECK_EVERY, TrialRunner
from ilc_pin.trial import Trial, make_trial

#: control(j, q_meas, v_meas) -> joint torque of physics step j, shape (nv,) [N m]
Control = Callable[[int, np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Physics:
    """One played trial at the physics rate: q, v (n+1, nv) true states; q_meas, v_meas
    (n+1, nv) what the sensors gave; tau (n, nv) the torque the controller applied [N m];
    diverged: the state left its bounds, became non-finite, or MuJoCo reported an unstable
    acceleration (then the samples after it are NaN)."""

    q: np.ndarray
    v: np.ndarray
    q_meas: np.ndarray
    v_meas: np.ndarray
    tau: np.ndarray
    diverged: bool


class MujocoSim:
    """Plays torque controls into a compiled `MujocoArm`.

    armature, frictionloss, damping: per joint (nv,) or None (armature/frictionloss 0,
    damping the URDF's); q_std, v_std: sensor noise. Gravity compensation by the robot is
    compiled into the arm (`compile_arm`)."""

    def __init__(self, arm: MujocoArm, armature: np.ndarray | None = None,
                 frictionloss: np.ndarray | None = None, damping: np.ndarray | None = None,
                 q_std: np.ndarray | float = 0.0,
                 v_std: np.ndarray | float = 0.0, seed: int = 0,
                 state_limit: float = 1e3) -> None:
        self.arm = arm
        m, dof = arm.model, arm.dof_index
        if armature is not None:
            m.dof_armature[dof] = armature
        if frictionloss is not None:
            m.dof_frictionloss[dof] = frictionloss
        if damping is not None:
            m.dof_damping[dof] = damping
        self.q_std = np.broadcast_to(np.asarray(q_std, float), (arm.nv,))
        self.v_std = np.broadcast_to(np.asarray(v_std, float), (arm.nv,))
        self.seed = seed
        self.state_limit = state_limit

    @property
    def noisy(self) -> bool:
        return bool(np.any(self.q_std) or np.any(self.v_std))

    @property
    def timestep(self) -> float:
        return float(self.arm.model.opt.timestep)

    def play(self, q0: np.ndarray, v0: np.ndarray, steps: int, control: Control,
             index: int = 0) -> Physics:
        """Start at rest state (q0, v0), run `steps` physics steps with control()."""
        mj, arm = self.arm.mujoco, self.arm
        model, data, dof = arm.model, arm.data, arm.dof_index
        mj.mj_resetData(model, data)
        arm.set_state(q0, v0)
        nv = arm.nv
        q, v = np.full((steps + 1, nv), np.nan), np.full((steps + 1, nv), np.nan)
        tau = np.zeros((steps, nv))
        rng = np.random.default_rng([self.seed, index])
        nq = self.q_std * rng.standard_normal((steps + 1, nv))
        nv_ = self.v_std * rng.standard_normal((steps + 1, nv))
        q[0], v[0] = q0, v0
        bad = mj.mjtWarning.mjWARN_BADQACC
        diverged = False
        for j in range(steps):
            tau[j] = control(j, q[j] + nq[j], v[j] + nv_[j])
            data.qfrc_applied[dof] = tau[j]
            mj.mj_step(model, data)
            q[j + 1], v[j + 1] = arm.state()
            if j % CHECK_EVERY == 0 or j == steps - 1:
                if data.warning[bad].number > 0 or not (
                        np.abs(q[j + 1]).max() < self.state_limit
                        and np.abs(v[j + 1]).max() < self.state_limit):
                    q[j + 1:], v[j + 1:] = np.nan, np.nan
                    diverged = True
                    break
        return Physics(q, v, q + nq, v + nv_, tau, diverged)


@dataclass(frozen=True)
class MujocoTrialRunner:
    """A trial source with `TrialRunner.run`'s signature: plays u_ff through the channel
    and records the trial on the learning grid t (every `substeps`-th physics sample).

    At every controller update the joint torque is u = sat(P u_ff_k + u_fb) + d_k, u_fb the
    robot's feedback law on r(t) - y (torque channel: `feedback:`; position channel: the
    joint servo, with P its stiffness, so u = Kp (q_ref + offset - q) + Kv (v_ref - q_dot));
    the robot's own gravity compensation, if any, is MuJoCo's (`MujocoSim`). The controller
    updates every `control_every` physics steps and holds its torque in between.
    u_fb, u in the record are the controller's output at the learning samples."""

    sim: MujocoSim
    output: OutputMap
    feedback: Feedback
    t: np.ndarray
    r: np.ndarray
    q0: np.ndarray
    v0: np.ndarray
    substeps: int
    u_limit: np.ndarray | None = None
    conditions: Conditions | None = None
    input_gain: np.ndarray | None = None
    control_every: int = 1

    def run(self, index: int, u_ff: np.ndarray, phase: str = "tracking") -> Trial:
        """Play one trial with learned signal u_ff, shape (N, nv); returns its record."""
        N, S, every = len(u_ff), self.substeps, self.control_every
        c = None if self.conditions is None else self.conditions.for_trial(
            index, self.q0, self.v0)
        q0, v0 = (self.q0, self.v0) if c is None else (c.q0, c.v0)
        d = np.zeros_like(u_ff) if c is None else c.torque
        drive = u_ff if self.input_gain is None else u_ff @ self.input_gain.T
        fb, measure, r, lim = self.feedback, self.output.measure, self.r, self.u_limit
        free = isinstance(fb, NoFeedback)
        u_fb = np.zeros_like(u_ff)
        u_all = np.zeros_like(u_ff)
        held = {"u": np.zeros(u_ff.shape[1]), "fb": np.zeros(u_ff.shape[1])}

        def control(j: int, qm: np.ndarray, vm: np.ndarray) -> np.ndarray:
            k, s = divmod(j, S)
            if j % every == 0:
                if c is not None:
                    qm, vm = qm + c.q_noise[k], vm + c.v_noise[k]
                u = drive[k]
                if not free:
                    rj = r[k] if s == 0 else r[k] + (s / S) * (r[k + 1] - r[k])
                    held["fb"] = fb(rj - measure(qm, vm), vm)
                    u = u + held["fb"]
                held["u"] = u if lim is None else np.clip(u, -lim, lim)
            if s == 0:
                u_fb[k], u_all[k] = held["fb"], held["u"]
            return held["u"] + d[k]

        with np.errstate(all="ignore"):
            phys = self.sim.play(q0, v0, N * S, control, index)
        q, v = phys.q_meas[::S], phys.v_meas[::S]
        if c is not None:
            q, v = q + c.q_noise, v + c.v_noise
        extra = ({"q_true": phys.q[::S], "v_true": phys.v[::S]}
                 if c is not None or self.sim.noisy else {})
        return make_trial(index, self.t, q, v, u_ff.copy(), u_fb, u_all, self.r, self.output,
                          phase, phys.diverged, extra)


def build_mujoco_runner(cfg: Config, twin: TrialRunner) -> MujocoTrialRunner:
    """The MuJoCo trial source of a config with `plant.type: mujoco`; `twin` is the
    Pinocchio trial runner built from the same config (its plant's robot, output, feedback
    or servo, input gain, grid, start state, limits and conditions are reused). When the
    robot compensates gravity (channel), MuJoCo keeps gravity and compensates it itself."""
    mc = cfg.plant.mujoco or MujocoCfg()
    dt = cfg.time.dt
    per = "plant.mujoco."
    substeps = _ratio(dt, mc.timestep, "time.dt", per + "timestep")
    every = 1 if mc.control_timestep is None else _ratio(
        mc.control_timestep, mc.timestep, per + "control_timestep", per + "timestep")
    servo = cfg.plant.servo or cfg.channel.servo
    if isinstance(servo, SecondOrderServoCfg):
        raise ConfigError("'plant.type': the MuJoCo plant simulates the arm's dynamics, so "
                          "its position servo must be a torque servo (servo type 'pd'); "
                          "the 'second_order' servo hides the dynamics: use plant type torque")
    robot_cfg = cfg.plant.robot or cfg.robot
    robot = twin.plant.robot  # type: ignore[attr-defined]
    nv = robot.nv
    compensated = gravity_removed(cfg, servo)
    arm = compile_arm(robot, robot_cfg.inertia, robot_cfg.payloads, mc.timestep,
                      mc.integrator, robot_cfg.gravity, compensated)
    noise = mc.noise
    sim = MujocoSim(
        arm, _per_joint(mc.armature, nv, per + "armature"),
        _per_joint(mc.frictionloss, nv, per + "frictionloss"),
        None if mc.damping is None else _per_joint(mc.damping, nv, per + "damping"),
        q_std=_per_joint(noise and noise.q_std, nv, per + "noise.q_std"),
        v_std=_per_joint(noise and noise.v_std, nv, per + "noise.v_std"),
        seed=noise.seed if noise else 0, state_limit=twin.state_limit)
    return MujocoTrialRunner(sim, twin.output, twin.feedback, twin.t, twin.r, twin.q0,
                             twin.v0, substeps, twin.u_limit, twin.conditions,
                             twin.input_gain, every)


def _ratio(long: float, short: float, long_path: str, short_path: str) -> int:
    """long / short as a whole number >= 1, or a ConfigError naming both fields."""
    n = int(round(long / short))
    if n < 1 or abs(n * short - long) > 1e-9 * long:
        raise ConfigError(f"'{short_path}': {long_path} = {long} s must be a whole multiple "
                          f"of {short_path} = {short} s; choose {short_path} = "
                          f"{long_path} / k")
    return n


def play_command(sim: MujocoSim, t: np.ndarray, command: np.ndarray, channel: str,
                 q_ref: np.ndarray, v_ref: np.ndarray, Kp: np.ndarray, Kv: np.ndarray,
                 q0: np.ndarray, v0: np.ndarray, index: int = 0) -> Physics:
    """Play a command as a robot's controller does (the arrays of command.npz), one
    controller update per physics step, the command held over each of its samples:

        torque:    u = command_k + Kp (q_ref(t) - q) + Kv (v_ref(t) - q_dot)
        position:  u = Kp (command_k - q) + Kv (v_ref(t) - q_dot)     (command = q_cmd)

    t (N,) [s] the command's sample times (a uniform grid from 0); q_ref, v_ref (N+1, nv)
    on the grid t plus its end, interpolated linearly at physics time; Kp, Kv (nv, nv) the
    robot's own gains. Plays T = N dT; returns the physics-rate record."""
    h = sim.timestep
    dT = float(t[1] - t[0]) if len(t) > 1 else h
    grid = np.append(t, t[-1] + dT)
    steps = int(round(len(t) * dT / h))
    times = np.arange(steps + 1) * h
    k_of = np.minimum((times / dT + 1e-9).astype(int), len(t) - 1)
    q_r = np.column_stack([np.interp(times, grid, q_ref[:, j]) for j in range(q_ref.shape[1])])
    v_r = np.column_stack([np.interp(times, grid, v_ref[:, j]) for j in range(v_ref.shape[1])])
    position = channel == "position"

    def control(j: int, qm: np.ndarray, vm: np.ndarray) -> np.ndarray:
        cmd = command[k_of[j]]
        if position:
            return Kp @ (cmd - qm) + Kv @ (v_r[j] - vm)
        return cmd + Kp @ (q_r[j] - qm) + Kv @ (v_r[j] - vm)

    return sim.play(q0, v0, steps, control, index)
