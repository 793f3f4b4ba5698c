"""What the robot accepts: the channel (config section `channel:`).

The learner always models the plant input as u = P u_ff + u_fb (`LearnerModel`,
`TrialRunner`), u a joint torque (or, for an ideal servo, a joint acceleration):

- torque: u_ff is a joint torque [N m] added to the robot's own feedback (`feedback:`),
  P = I. Terms the robot adds itself (`robot_compensates: [gravity]`, Franka-style "torque
  without gravity") are left out: the learner's model and the simulated plant then have
  those terms removed (gravity set to zero), so the learned signal *is* the command, i.e.
  the full torque the arm needs minus the compensated model terms.
- position: u_ff is an offset [rad] to the commanded joint positions; the robot plays
  q_cmd = q_ref + offset. The robot's joint servo is modelled: `pd` gives the joint torque
  u = Kp (q_cmd - q) + Kv (v_ref - q_dot) [+ g(q)] = Kp offset + PD(e), so P = Kp and the
  servo is the feedback (gravity compensated: gravity removed from the model);
  `second_order` gives q_ddot = w^2 (q_cmd - q) + 2 zeta w (v_ref - q_dot): the kinematic
  model (18) with P = w^2 and PD feedback (w^2, 2 zeta w).

The learner's channel comes from `channel`, the simulated plant's servo from
`plant.servo` (default: the same), so a robot whose servo gains differ from the learner's
can be simulated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ilc_pin.config.sections import ChannelCfg, Config, PDServoCfg, RobotCfg, SecondOrderServoCfg
from ilc_pin.errors import ConfigError
from ilc_pin.sim.feedback import PD, Feedback


@dataclass(frozen=True)
class Servo:
    """A position servo as the learner's loop sees it: plant input P offset + PD(e);
    kinematic: the servo hides the arm's dynamics (a second-order servo)."""

    Kp: np.ndarray  # (nv, nv) feedback gain on q_ref - q
    Kv: np.ndarray  # (nv, nv) feedback gain on v_ref - q_dot
    P: np.ndarray  # (nv, nv) input gain on the offset
    kinematic: bool
    gravity_compensation: bool

    def feedback(self) -> Feedback:
        return PD(self.Kp, self.Kv)


def _per_joint(value: float | list[float], nv: int, path: str) -> np.ndarray:
    a = np.asarray(value, float)
    if a.ndim == 0:
        return np.full(nv, float(a))
    if a.shape != (nv,):
        raise ConfigError(f"'{path}': expected one number or {nv} values, got {value!r}")
    return a


def build_servo(cfg: PDServoCfg | SecondOrderServoCfg, nv: int, path: str) -> Servo:
    from ilc_pin.model.gains import gain_matrix

    if isinstance(cfg, PDServoCfg):
        Kp = gain_matrix(cfg.Kp, nv, nv, f"{path}.Kp")
        return Servo(Kp, gain_matrix(cfg.Kv, nv, nv, f"{path}.Kv"), Kp, False,
                     cfg.gravity_compensation)
    w = 2.0 * np.pi * _per_joint(cfg.bandwidth_hz, nv, f"{path}.bandwidth_hz")
    zeta = _per_joint(cfg.damping, nv, f"{path}.damping")
    return Servo(np.diag(w * w), np.diag(2.0 * zeta * w), np.diag(w * w), True, False)


def check_channel(cfg: Config) -> None:
    """Combinations the channel does not support, as ConfigErrors naming the field."""
    ch = cfg.channel
    if ch.type == "position":
        if cfg.output.type != "joint":
            raise ConfigError("'channel': the position channel needs a joint-space output "
                              "(output.type: joint); its offsets are joint positions")
        if cfg.feedback.type != "none":
            raise ConfigError("'feedback': with channel 'position' the robot's feedback is its "
                              "joint servo (channel.servo); set feedback.type: none")
        if cfg.plant.type not in ("torque", "mujoco", "external"):
            raise ConfigError("'plant.type': channel 'position' simulates the servo on the "
                              "rigid-body plant (type: torque or mujoco) or, for servo.type "
                              "second_order, on the ideal servo itself; remove plant.type")
        plant_servo = cfg.plant.servo or ch.servo
        assert ch.servo is not None and plant_servo is not None  # validated in config
        if plant_servo.type != ch.servo.type:
            raise ConfigError(f"'plant.servo.type' is '{plant_servo.type}' but "
                              f"'channel.servo.type' is '{ch.servo.type}'; they must match")
    else:
        if cfg.plant.servo is not None:
            raise ConfigError("'plant.servo' belongs to channel 'position'; remove it")
        if ch.robot_compensates and cfg.plant.type == "kinematic":
            raise ConfigError("'channel.robot_compensates': the kinematic plant has no model "
                              "terms to leave out; remove it or use plant.type: torque")


def without_gravity(robot: RobotCfg) -> RobotCfg:
    return robot.replace(update={"gravity": (0.0, 0.0, 0.0)})


def gravity_removed(cfg: Config, servo: PDServoCfg | SecondOrderServoCfg | None) -> bool:
    """Whether the robot adds gravity itself (so the model used with this channel has none)."""
    if cfg.channel.type == "torque":
        return "gravity" in cfg.channel.robot_compensates
    return isinstance(servo, PDServoCfg) and servo.gravity_compensation


def learner_servo(cfg: Config, nv: int) -> Servo | None:
    if cfg.channel.type != "position":
        return None
    assert cfg.channel.servo is not None
    return build_servo(cfg.channel.servo, nv, "channel.servo")


def plant_servo(cfg: Config, nv: int) -> Servo | None:
    if cfg.channel.type != "position":
        return None
    if cfg.plant.servo is None:
        return learner_servo(cfg, nv)
    return build_servo(cfg.plant.servo, nv, "plant.servo")


def robot_gains(cfg: Config, nv: int, feedback: Feedback) -> tuple[np.ndarray, np.ndarray]:
    """(Kp, Kv), each (nv, nv), of the feedback that tracks q_ref, v_ref on the robot: the
    configured joint feedback (torque channel) or the servo model (position channel);
    zero where there is none."""
    servo = learner_servo(cfg, nv)
    if servo is not None:
        return servo.Kp.copy(), servo.Kv.copy()
    law = feedback.linear()
    if law is None:
        return np.zeros((nv, nv)), np.zeros((nv, nv))
    K, on = law
    if on == "v":  # u_fb = K v = -Kv v
        return np.zeros((nv, nv)), -K[:, :nv].copy()
    if K.shape[1] != 2 * nv:
        return np.zeros((nv, nv)), np.zeros((nv, nv))
    return K[:, :nv].copy(), K[:, nv:].copy()


@dataclass(frozen=True)
class Channel:
    """Turns the learned signal u_ff (N, nv) into what the robot plays and back."""

    type: str
    compensates: tuple[str, ...] = ()

    @classmethod
    def from_config(cls, cfg: ChannelCfg) -> "Channel":
        return cls(cfg.type, tuple(cfg.robot_compensates))

    @property
    def unit(self) -> str:
        return "rad" if self.type == "position" else "N m"

    def command(self, u_ff: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
        """The samples the robot plays, (N, nv): the torque u_ff, or q_ref_k + offset_k."""
        if self.type == "position":
            return q_ref[: len(u_ff)] + u_ff
        return np.array(u_ff, float)

    def learned(self, command: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
        """The inverse of `command`."""
        if self.type == "position":
            return command - q_ref[: len(command)]
        return np.array(command, float)
