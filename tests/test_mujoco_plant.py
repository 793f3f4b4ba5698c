"""The MuJoCo plant: the URDF compiled into MuJoCo has Pinocchio's dynamics, a free trial
agrees with the Pinocchio plant to the integrators' accuracy, and the non-ideal parts
(armature, friction loss, damping, noise) act as MuJoCo defines them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from ilc_pin.config.sections import parse_config
from ilc_pin.errors import ConfigError
from ilc_pin.experiment import build_experiment
from ilc_pin.sim.feedback import NoFeedback
from ilc_pin.sim.mujoco_model import compile_arm, urdf_for_mujoco
from ilc_pin.sim.mujoco_plant import MujocoSim, MujocoTrialRunner
from ilc_pin.model.outputs import JointOutput
from ilc_pin.sim.plant import TorquePlant
from ilc_pin.model.robot import InertiaOverride, Payload, load_robot
from ilc_pin.sim.rollout import TrialRunner
from ilc_pin.trial import Trial

pytest.importorskip("mujoco")

ROOT = Path(__file__).resolve().parent.parent


def random_state(robot, rng):
    lo, hi = robot.limits.q_min, robot.limits.q_max
    return rng.uniform(np.maximum(lo, -3.0), np.minimum(hi, 3.0)), rng.uniform(-2, 2, robot.nv)


@pytest.mark.parametrize("name", ["planar_2link", "ur5", "panda"])
def test_mujoco_inertia_and_bias_forces_equal_pinocchio_at_20_random_states(name) -> None:
    robot = load_robot(name)
    arm = compile_arm(robot)
    rng = np.random.default_rng(11)
    for _ in range(20):
        q, v = random_state(robot, rng)
        M = robot.M(q)
        bias = pin.rnea(robot.model, robot.data, q, v, np.zeros(robot.nv))
        np.testing.assert_allclose(arm.M(q), M, rtol=0, atol=1e-8 * np.abs(M).max())
        np.testing.assert_allclose(arm.bias(q, v), bias, rtol=0, atol=1e-8 * np.abs(bias).max())
        np.testing.assert_allclose(arm.gravity(q), robot.n(q, 0 * v), rtol=0,
                                   atol=1e-8 * np.abs(bias).max())


def test_the_panda_fingers_are_fixed_and_the_joint_order_is_pinocchios() -> None:
    robot = load_robot("panda")
    arm = compile_arm(robot)
    assert arm.model.nv == 7 and arm.joint_names == robot.joint_names
    names = [arm.model.joint(int(i)).name for i in range(arm.model.njnt)]
    assert "panda_finger_joint1" not in names
    text = urdf_for_mujoco(robot)
    assert "<visual" not in text and "<collision" not in text and 'fusestatic="false"' in text


def test_inertia_changes_and_payloads_reach_the_mujoco_model() -> None:
    changes = dict(inertia_overrides=[InertiaOverride("panda_link3", 1.3)],
                   payloads=[Payload("panda_hand", 0.8, (0.0, 0.05, 0.1))])
    robot = load_robot("panda", **changes)
    arm = compile_arm(robot, changes["inertia_overrides"], changes["payloads"])
    q, v = random_state(robot, np.random.default_rng(2))
    np.testing.assert_allclose(arm.M(q), robot.M(q), rtol=0, atol=1e-10)
    assert np.abs(robot.M(q) - load_robot("panda").M(q)).max() > 1e-2  # the change is seen


def test_armature_adds_to_the_diagonal_of_the_inertia_matrix() -> None:
    robot = load_robot("ur5")
    sim = MujocoSim(compile_arm(robot), armature=np.full(6, 0.1))
    q, _ = random_state(robot, np.random.default_rng(3))
    np.testing.assert_allclose(sim.arm.M(q), robot.M(q) + 0.1 * np.eye(6), atol=1e-12)


def free_trials(name, dt_pin, dt_mujoco, T, integrator="rk4"):
    """A free (no feedback) trial on both plants, with the inverse-dynamics torque of a
    smooth motion as feedforward; returns the two trials."""
    robot = load_robot(name)
    nv = robot.nv
    N = int(round(T / dt_pin))
    t = np.arange(N + 1) * dt_pin
    q0 = 0.5 * (robot.limits.q_min + robot.limits.q_max) if name == "panda" else \
        np.linspace(0.2, 0.6, nv)
    w = 2 * np.pi
    q_r = q0 + 0.2 * (1 - np.cos(w * t))[:, None]
    v_r = np.repeat((0.2 * w * np.sin(w * t))[:, None], nv, 1)
    a_r = np.repeat((0.2 * w * w * np.cos(w * t))[:, None], nv, 1)
    u = np.array([pin.rnea(robot.model, robot.data, q_r[k], v_r[k], a_r[k])
                  + robot.damping * v_r[k] for k in range(N)])
    r = np.hstack([q_r, v_r])
    out, fb, zero = JointOutput(nv), NoFeedback(nv), np.zeros(nv)
    pinocchio = TrialRunner(TorquePlant(robot, dt_pin), out, fb, t, r, q0, zero).run(0, u)
    S = int(round(dt_pin / dt_mujoco))
    arm = compile_arm(robot, timestep=dt_mujoco, integrator=integrator)
    mujoco = MujocoTrialRunner(MujocoSim(arm), out, fb, t, r, q0, zero, S).run(0, u)
    return pinocchio, mujoco


def l2_gap(a: Trial, b: Trial) -> float:
    """|sqrt(J_a) - sqrt(J_b)|: by the triangle inequality of the (trapezoid-weighted) L2
    norm that defines J it is at most ||q_a - q_b|| <= sqrt(nv) max |q_a - q_b|."""
    return abs(np.sqrt(a.J) - np.sqrt(b.J))


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_a_free_trial_agrees_with_the_pinocchio_plant_to_the_integrators_accuracy(name) -> None:
    T = 1.0 if name == "ur5" else 0.5
    a, b = free_trials(name, 1e-3, 1e-3, T)
    # Both RK4 at 1 kHz: the same integrator on the same dynamics, so they differ by
    # rounding only: at most one rounding of q per step, accumulated linearly over the N
    # steps, N eps max|q| (2.2e-13 rad UR5, 2.5e-13 Panda); measured 7e-15 and 1.3e-14.
    N = len(a.q) - 1
    assert np.abs(a.q - b.q).max() <= N * np.finfo(float).eps * np.abs(a.q).max()
    # Pinocchio's RK4 at h = 4 ms against MuJoCo's RK4 at h/4 and h/2 (the input held over
    # h in both): a global error C h^4 gives the gaps C h^4 (1 - 1/256) and C h^4 (1 - 1/16),
    # in the ratio 1.0625. The next term, O(h^5), changes it by about h w = 2.5 % (the
    # 1 Hz motion, w = 2 pi rad/s); measured 1.0624 (UR5), 1.0639 (Panda). A first-order
    # integrator would give 1.5.
    a, quarter = free_trials(name, 4e-3, 1e-3, T)
    _, half = free_trials(name, 4e-3, 2e-3, T)
    gap, gap_half = np.abs(a.q - quarter.q).max(), np.abs(a.q - half.q).max()
    assert gap > 1e-12  # not the same integrator step: the h^4 error is seen
    assert gap / gap_half == pytest.approx((1 - 1 / 256) / (1 - 1 / 16), rel=0.025)
    assert np.isfinite(quarter.J)
    assert l2_gap(a, quarter) <= np.sqrt(a.q.shape[1]) * gap


def test_implicitfast_is_first_order_so_it_agrees_only_to_millirad() -> None:
    # MuJoCo's implicitfast (semi-implicit Euler) against RK4 at 4 ms (whose own error,
    # 1.4e-7 rad, is negligible here): a first-order global error C h halves with h.
    # Measured 1.09e-2, 5.4e-3, 2.7e-3 rad at 2, 1, 0.5 ms (ratios 2.007, 2.003); the next
    # term, O(h^2), changes a ratio by about h w <= 1.3 % at 2 ms.
    gaps = []
    for h in (2e-3, 1e-3, 0.5e-3):
        a, b = free_trials("panda", 4e-3, h, 0.5, "implicitfast")
        gaps.append(np.abs(a.q - b.q).max())
    assert gaps[0] / gaps[1] == pytest.approx(2.0, rel=0.013)
    assert gaps[1] / gaps[2] == pytest.approx(2.0, rel=0.013)


def planar_config(**mujoco) -> dict:
    return {"robot": {"source": "planar_2link", "gravity": [0.0, 0.0, 0.0]},
            "plant": {"type": "mujoco", "mujoco": mujoco},
            "time": {"dt": 0.01, "T": 0.5},
            "reference": {"type": "cosine", "amplitude": [0.4, -0.3], "omega": 6.283185307179586,
                          "start": [0.3, 0.4]},
            "initial_state": {"velocity": "at_rest"},
            "feedback": {"type": "pd", "Kp": 50.0, "Kv": 5.0},
            "learning": {"updates": [{"law": 2, "operator": "b", "Lp": 50.0, "Lv": 5.0}]},
            "stop": {"tolerance": 1e-12, "max_iterations": 3}}


def test_friction_loss_holds_the_arm_against_a_torque_below_it() -> None:
    cfg = planar_config(frictionloss=2.0)
    cfg["feedback"] = {"type": "none"}
    exp = build_experiment(parse_config(cfg))
    u = np.full((50, 2), 1.5)  # below the 2 N m friction loss: the arm (nearly) stays put
    held = np.abs(exp.runner.run(0, u).q - exp.runner.q0).max()
    cfg["plant"]["mujoco"] = {}
    free = build_experiment(parse_config(cfg)).runner
    moved = np.abs(free.run(0, u).q - free.q0).max()
    # MuJoCo's friction loss is a soft constraint (default solref 0.02 s): the held arm
    # creeps, measured 5.2 mrad in 0.5 s against 316 mrad without friction.
    assert held < 0.03 * moved and moved > 0.1


def test_a_mujoco_config_learns_through_the_same_loop(tmp_path) -> None:
    exp = build_experiment(parse_config(planar_config(damping=[0.5, 0.5], armature=0.01)))
    assert isinstance(exp.runner, MujocoTrialRunner) and exp.runner.substeps == 10
    np.testing.assert_allclose(exp.runner.sim.arm.model.dof_damping, [0.5, 0.5])
    summary = exp.loop.run(tmp_path / "run", exp.config.resolved())
    J = summary["J"]
    assert len(J) == 4 and J[-1] < 0.2 * J[0]


def test_sensor_noise_is_seeded_per_trial_and_kept_apart_from_the_true_state() -> None:
    cfg = planar_config(noise={"q_std": 1e-3, "seed": 4})
    runner = build_experiment(parse_config(cfg)).runner
    a, b, c = (runner.run(i, np.zeros((50, 2))) for i in (1, 1, 2))
    np.testing.assert_array_equal(a.q, b.q)
    assert np.abs(a.q - c.q).max() > 0
    noise = a.q - a.extra["q_true"]
    assert 0.5e-3 < noise.std() < 2e-3


def test_a_physics_timestep_that_does_not_divide_dt_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="plant.mujoco.timestep"):
        build_experiment(parse_config(planar_config(timestep=0.003)))


def test_a_mujoco_section_on_another_plant_type_is_a_config_error() -> None:
    cfg = planar_config(armature=0.1)
    cfg["plant"]["type"] = "torque"
    with pytest.raises(ConfigError, match="belongs to plant type 'mujoco'"):
        parse_config(cfg)


def test_without_mujoco_installed_a_mujoco_config_exits_2_naming_the_extra(tmp_path) -> None:
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(planar_config()))
    blocker = ("import sys; sys.modules['mujoco'] = None\n"  # `import mujoco` now fails
               "from ilc_pin.cli import main\n"
               f"sys.exit(main(['run', {str(path)!r}, '--out', {str(tmp_path / 'out')!r}]))")
    done = subprocess.run([sys.executable, "-c", blocker], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)
    assert done.returncode == 2, done.stderr
    assert "ilc_pin[mujoco]" in done.stderr and "Traceback" not in done.stderr


def robot_config(name: str, **plant) -> dict:
    data = yaml.safe_load((ROOT / "configs" / "robot" / name).read_text())
    data["plant"] = plant
    data["stop"]["max_iterations"] = 0
    return data


@pytest.mark.parametrize("name", ["panda_torque_circle.yaml", "ur5_position_circle.yaml"])
def test_on_the_exact_model_mujoco_plays_the_channel_as_the_pinocchio_plant(name) -> None:
    # Panda: torque channel, gravity by the robot (MuJoCo's gravcomp against a learner model
    # without gravity); UR5: the position servo with gravity compensation inside MuJoCo.
    # Both RK4 at 1 kHz: measured 1e-13 rad apart over the 2 s trial.
    mj = build_experiment(parse_config(robot_config(name, type="mujoco")))
    pin_ = build_experiment(parse_config(robot_config(name)))
    assert mj.runner.sim.arm.model.ngravcomp > 0
    u = np.zeros((mj.config.time.N, mj.robot.nv))
    a, b = mj.runner.run(0, u), pin_.runner.run(0, u)
    assert np.abs(a.q - b.q).max() < 1e-10 and a.J == pytest.approx(b.J, rel=1e-8)
    np.testing.assert_allclose(a.u, b.u, atol=1e-8 * np.abs(b.u).max())


def test_a_slower_controller_holds_its_torque_between_updates() -> None:
    cfg = planar_config(timestep=0.005, control_timestep=0.01)
    cfg["time"]["dt"] = 0.005
    runner = build_experiment(parse_config(cfg)).runner
    assert runner.control_every == 2
    trial = runner.run(0, np.zeros((100, 2)))
    np.testing.assert_array_equal(trial.u[1::2], trial.u[0::2])  # held over 2 samples
    assert np.abs(np.diff(trial.u[0::2], axis=0)).max() > 0
    with pytest.raises(ConfigError, match="control_timestep"):
        build_experiment(parse_config(planar_config(control_timestep=0.0015)))
