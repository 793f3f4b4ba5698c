"""Plants: one RK4 step with zero-order hold, for the torque-driven and kinematic models."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ilc_pin.sim.plant import KinematicPlant, TorquePlant, _rk4_manifold
from ilc_pin.model.robot import load_robot


def textbook_rk4(f, q, v, u, h):
    """Classical RK4 on x = (q, v), x_dot = (v, f(q, v, u)), u held constant."""
    k1 = (v, f(q, v, u))
    k2 = (v + h / 2 * k1[1], f(q + h / 2 * k1[0], v + h / 2 * k1[1], u))
    k3 = (v + h / 2 * k2[1], f(q + h / 2 * k2[0], v + h / 2 * k2[1], u))
    k4 = (v + h * k3[1], f(q + h * k3[0], v + h * k3[1], u))
    return (q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
            v + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]))


def test_the_optimised_rk4_step_is_the_textbook_rk4_step() -> None:
    robot = load_robot("panda")
    plant = TorquePlant(robot, 1e-3)
    rng = np.random.default_rng(0)
    for _ in range(10):
        q, v, u = robot.neutral() + rng.normal(size=7), rng.normal(size=7), rng.normal(size=7) * 5
        fast = plant.step(q, v, u)
        slow = textbook_rk4(plant.accel, q, v, u, 1e-3)
        np.testing.assert_allclose(fast[0], slow[0], rtol=0, atol=1e-13)
        np.testing.assert_allclose(fast[1], slow[1], rtol=0, atol=1e-12)


def test_the_manifold_rk4_agrees_on_a_vector_space_model() -> None:
    robot = load_robot("planar_2link")
    plant = TorquePlant(robot, 5e-3)
    q, v, u = np.array([1.0, -1.0]), np.array([0.2, 3.0]), np.array([4.0, -2.0])
    manifold = _rk4_manifold(robot.model, plant.accel, q, v, u, 5e-3)
    for a, b in zip(plant.step(q, v, u), manifold):
        np.testing.assert_allclose(a, b, atol=1e-13)


def test_rk4_error_falls_with_the_fourth_power_of_the_step() -> None:
    robot = load_robot("planar_2link", gravity=(0, -9.81, 0))
    q0, v0, u = np.array([1.0, -1.0]), np.array([0.0, 3.0]), np.array([5.0, 1.0])

    def simulate(h: float, T: float = 0.4) -> np.ndarray:
        plant, q, v = TorquePlant(robot, h), q0, v0
        for _ in range(int(round(T / h))):
            q, v = plant.step(q, v, u)
        return np.concatenate([q, v])

    exact = simulate(1e-4)
    errors = [np.abs(simulate(h) - exact).max() for h in (0.02, 0.01)]
    assert 12 < errors[0] / errors[1] < 20  # 2^4 = 16


def test_friction_from_the_urdf_damping_is_applied() -> None:
    robot = load_robot("planar_2link", gravity=None)
    plant = TorquePlant(robot, 1e-3)
    q, v = np.array([0.5, 0.5]), np.array([1.0, 0.0])
    # With no torque, no gravity and no motion of joint 2 initially, friction decelerates 1.
    expected = np.linalg.solve(robot.M(q), -robot.n(q, v))
    np.testing.assert_allclose(plant.accel(q, v, np.zeros(2)), expected, atol=1e-12)
    assert robot.damping.tolist() == [1.0, 1.0]


def test_the_kinematic_plant_integrates_v_dot_equals_u_minus_D_v() -> None:
    plant = KinematicPlant(3, 0.02, np.full(3, 10.0))
    q, v, u = np.zeros(3), np.ones(3), np.array([1.0, 0.0, -1.0])
    qn, vn = plant.step(q, v, u)
    # RK4 on the linear v_dot = u - D v multiplies (v - u/D) by R(z) = sum_{j<=4} z^j / j!
    D, h = 10.0, 0.02
    z = -D * h
    R = 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24
    np.testing.assert_allclose(vn, u / D + (v - u / D) * R, atol=1e-14)
    np.testing.assert_allclose(vn, u / D + (v - u / D) * np.exp(z), atol=3e-6)
    assert np.allclose(plant.B_block(q), np.eye(3))


def test_the_plant_owns_its_data_and_never_changes_the_model() -> None:
    robot = load_robot("planar_2link")
    before = pin.Model(robot.model)
    plant = TorquePlant(robot, 5e-3)
    plant.step(np.zeros(2), np.zeros(2), np.ones(2))
    assert plant._data is not robot.data
    assert robot.model == before
