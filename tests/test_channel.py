"""The channel (config `channel:`): torque with terms the robot compensates itself, and
position offsets through a modelled joint servo, in the simulated plant of `run` and in the
learner's input matrix and linearisation."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from ilc_pin.config.sections import parse_config
from ilc_pin.errors import ConfigError
from ilc_pin.experiment import build_experiment
from ilc_pin.learning.linearization import Linearizer

ROOT = Path(__file__).resolve().parent.parent
ROBOT_CONFIGS = ROOT / "configs" / "robot"


def robot_config(name: str, T: float = 0.5, **changes) -> dict:
    data = yaml.safe_load((ROBOT_CONFIGS / f"{name}.yaml").read_text())
    data["time"] = {"dt": 0.001, "T": T}
    for key, value in changes.items():
        data[key] = copy.deepcopy(value)
    return data


def learn(data: dict, iterations: int) -> list:
    ex = build_experiment(parse_config(data))
    trials = [ex.runner.run(0, ex.loop.initial_u_ff())]
    for i in range(iterations):
        _, u = ex.loop.next_input(trials)
        trials.append(ex.runner.run(i + 1, u))
    return trials


def test_shipped_robot_configs_start_at_rest():
    for path in sorted(ROBOT_CONFIGS.glob("*.yaml")):
        ex = build_experiment(parse_config(yaml.safe_load(path.read_text())))
        nv = ex.robot.nv
        assert np.all(ex.runner.v0 == 0.0), path.name
        assert np.abs(ex.runner.r[0, nv:]).max() < 1e-12, path.name  # reference at rest
        assert np.abs(ex.runner.r[-1, nv:]).max() < 1e-12, path.name  # and stops
        assert ex.config.time.dt == 0.001 and ex.config.time.T == 2.0


def test_position_channel_drives_the_plant_through_the_servo():
    """Zero offset: the servo alone tracks q_ref with a lag; a constant offset d moves the
    rest pose by d (gravity-compensated PD servo: Kp (q_ref + d - q) = 0 at rest)."""
    data = robot_config("ur5_position_circle", T=0.5)
    data["reference"] = {"type": "cosine", "amplitude": [0.0] * 6, "omega": 1.0,
                         "start": data["reference"]["start"]}
    ex = build_experiment(parse_config(data))
    N, nv = ex.config.time.N, ex.robot.nv
    d = np.array([0.0, 0.01, -0.02, 0.0, 0.0, 0.0])
    trial = ex.runner.run(0, np.tile(d, (N, 1)))
    assert np.allclose(trial.q[-1] - ex.runner.q0, d, atol=2e-4)
    # the recorded u is the servo's torque: Kp d + PD(e), not the offset itself
    Kp = np.diag(data["channel"]["servo"]["Kp"])
    assert np.allclose(trial.u, trial.u_ff @ Kp.T + trial.u_fb)


@pytest.mark.parametrize("name", ["ur5_position_circle", "panda_torque_circle"])
def test_linearisation_of_the_channel_predicts_the_plant(name):
    """The learner's closed loop (servo or feedback, input gain, gravity left to the robot)
    predicts the plant's response to a small change of the learned signal."""
    ex = build_experiment(parse_config(robot_config(name, T=0.3)))
    N, nv = ex.config.time.N, ex.robot.nv
    u0 = np.zeros((N, nv))
    base = ex.runner.run(0, u0)
    lin = Linearizer(ex.learner)(base)
    scale = 1e-4 if name.startswith("ur5") else 1e-2  # rad or N m
    du = scale * np.sin(np.linspace(0, 6, N))[:, None] * np.linspace(1, 2, nv)
    moved = ex.runner.run(1, u0 + du)
    dx, pred = np.zeros(2 * nv), [np.zeros(2 * nv)]
    for k in range(N):
        dx = lin.A[k] @ dx + lin.B[k] @ du[k]
        pred.append(dx)
    actual = np.hstack([moved.q - base.q, moved.v - base.v])
    assert np.abs(np.array(pred) - actual).max() < 1e-3 * np.abs(actual).max()


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ur5_position_circle", "panda_torque_circle"])
def test_norm_optimal_learns_each_channel_in_simulation(name):
    """`run` with the channel: with an exact model, J falls by orders of magnitude."""
    trials = learn(robot_config(name, T=0.5), 2)
    assert trials[0].J > 1e-4 and trials[2].J < 1e-4 * trials[0].J


def test_torque_without_gravity_is_the_full_torque_minus_gravity():
    """Franka-style: the learned command plus feedback equals the torque the arm needs
    minus gravity, which the robot adds itself (its plant has no gravity left)."""
    data = robot_config("panda_torque_circle", T=0.5)
    trials = learn(data, 2)
    last = trials[-1]
    assert last.J < 1e-7
    ex = build_experiment(parse_config(data))
    model, nv = ex.robot.model, ex.robot.nv
    pdata = model.createData()
    q, v = last.q, last.v
    a = np.diff(v, axis=0) / ex.config.time.dt
    full = np.array([pin.rnea(model, pdata, q[k], 0.5 * (v[k] + v[k + 1]), a[k])
                     + model.damping * v[k] for k in range(len(a))])
    grav = np.array([pin.computeGeneralizedGravity(model, pdata, q[k]) for k in range(len(a))])
    sent = last.u_ff + last.u_fb
    assert np.abs(grav).max() > 10.0  # gravity is large ...
    assert np.abs(sent - (full - grav)).max() < 0.05 * np.abs(full - grav).max()  # ... and absent


def test_plant_servo_differs_from_the_learners():
    """plant.servo: the simulated robot's gains, unknown to the learner; learning still
    converges with norm-optimal ILC."""
    data = robot_config("ur5_position_circle", T=0.5)
    servo = dict(data["channel"]["servo"])
    servo["Kp"] = [0.8 * x for x in servo["Kp"]]
    servo["Kv"] = [0.8 * x for x in servo["Kv"]]
    data["plant"] = {"servo": servo}
    trials = learn(data, 3)
    ex = build_experiment(parse_config(data))
    assert not np.allclose(ex.runner.input_gain, ex.learner.input_gain)
    J = [t.J for t in trials]
    assert J[-1] < 1e-3 * J[0], J


@pytest.mark.parametrize("change, message", [
    ({"channel": {"type": "position"}}, "channel 'position' needs 'servo'"),
    ({"channel": {"type": "torque", "servo": {"type": "pd", "Kp": 1.0, "Kv": 1.0}}},
     "channel 'torque' takes no 'servo'"),
    ({"channel": {"type": "position", "servo": {"type": "pd", "Kp": 1.0, "Kv": 1.0}},
      "feedback": {"type": "pd", "Kp": 1.0, "Kv": 1.0}}, "set feedback.type: none"),
    ({"plant": {"servo": {"type": "pd", "Kp": 1.0, "Kv": 1.0}}},
     "'plant.servo' belongs to channel 'position'"),
    ({"channel": {"type": "position", "servo": {"type": "pd", "Kp": 1.0, "Kv": 1.0}},
      "plant": {"servo": {"type": "second_order", "bandwidth_hz": 5.0}}},
     "'plant.servo.type' is 'second_order'"),
    ({"channel": {"type": "position", "servo": {"type": "pd", "Kp": [1.0, 2.0], "Kv": 1.0}}},
     "'channel.servo.Kp'"),
    ({"channel": {"type": "torque", "robot_compensates": ["inertia"]}},
     "channel.robot_compensates"),
])
def test_channel_config_errors(change, message):
    data = robot_config("panda_torque_circle")
    data.pop("feedback")
    data.update(copy.deepcopy(change))
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(".", r"\.")):
        build_experiment(parse_config(data))


def test_second_order_servo_is_an_ideal_position_loop():
    """servo type second_order: the joint follows q_ddot = w^2 (q_cmd - q) + 2 zeta w
    (v_ref - q_dot) whatever the arm's inertia; norm-optimal ILC learns it."""
    data = robot_config("ur5_position_circle", T=0.5)
    data["channel"]["servo"] = {"type": "second_order", "bandwidth_hz": 8.0, "damping": 0.8}
    trials = learn(data, 1)
    assert trials[1].J < 1e-4 * trials[0].J
    ex = build_experiment(parse_config(data))
    w = 2 * np.pi * 8.0
    assert np.allclose(ex.learner.input_gain, w * w * np.eye(6))
