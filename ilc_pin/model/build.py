"""A config's robot section -> a `Robot`, and the limits a config sets on its input."""

from __future__ import annotations

import numpy as np

from ilc_pin.config.sections import Config, RobotCfg
from ilc_pin.errors import ConfigError, RobotError
from ilc_pin.model.gains import vector
from ilc_pin.model.robot import InertiaOverride, Payload, Robot, load_robot


def build_robot(cfg: RobotCfg, path: str = "robot") -> Robot:
    """A fresh Robot (own pin.Model) from a robot section at config path `path`."""
    try:
        return load_robot(
            cfg.source, gravity=cfg.gravity, locked_joints=cfg.locked_joints,
            inertia_overrides=[InertiaOverride(i.link, i.scale, i.mass) for i in cfg.inertia],
            payloads=[Payload(p.frame, p.mass, p.offset) for p in cfg.payloads],
            damping=cfg.damping, active_joints=cfg.active_joints)
    except RobotError as exc:
        if exc.field is None:
            raise
        raise ConfigError(f"'{path}.{exc.field}': {exc}") from None


def u_limit(cfg: Config, robot: Robot) -> np.ndarray | None:
    if cfg.saturation is None:
        return None
    lim = cfg.saturation.limit
    if lim == "urdf":
        return robot.limits.tau_max
    if isinstance(lim, list):
        return vector(lim, robot.nv, "saturation.limit")
    return np.full(robot.nv, float(lim))
