"""References: r2 is the time derivative of r1; shapes and starting values."""

from __future__ import annotations

import numpy as np
import pytest

from ilc_pin.model.reference import Circle, Cosine, RampStep

T = np.linspace(0.0, 0.5, 101)
REFS = [Circle(np.array([1.0, -1.0]), 0.5, 2 * np.pi),
        Circle(np.array([0.0, 0.1, 0.2]), 0.25, 2 * np.pi, (2, 0)),
        Cosine(np.array([0.0, 1.0]), np.array([0.3, -0.2]), np.pi)]


@pytest.mark.parametrize("ref", REFS)
def test_the_velocity_is_the_derivative_of_the_position(ref) -> None:
    h = 1e-6
    fd = (ref.position(T + h) - ref.position(T - h)) / (2 * h)
    np.testing.assert_allclose(ref.velocity(T), fd, atol=1e-7)
    np.testing.assert_allclose(ref.position(T[:1])[0], ref.start)
    assert ref.sample(T).shape == (len(T), 2 * ref.m)


def test_the_papers_circle_starts_with_velocity_a_omega_on_the_second_axis() -> None:
    r = Circle(np.array([1.0, -1.0]), 0.5, 2 * np.pi).sample(np.array([0.0]))[0]
    np.testing.assert_allclose(r, [1.0, -1.0, 0.0, np.pi], atol=1e-15)


def test_the_ramp_step_is_continuous_and_its_velocity_steps() -> None:
    ref = RampStep(np.array([1.0, -1.0]), np.array([-1.0, 1.0]), np.array([2.0, -2.0]), 0.2)
    r1 = ref.position(np.array([0.2 - 1e-12, 0.2, 0.2 + 1e-12]))
    np.testing.assert_allclose(r1[0], r1[2], atol=1e-11)
    np.testing.assert_allclose(ref.position(np.array([0.5]))[0], [1 - 0.2 + 0.6, -1 + 0.2 - 0.6])
    v = ref.velocity(np.array([0.1, 0.3]))
    np.testing.assert_allclose(v, [[-1, 1], [2, -2]])
