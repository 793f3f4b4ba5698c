"""Closed-form dynamics and kinematics of planar arms made of homogeneous bars.

An oracle for the tests: written from the textbook equations, independent of Pinocchio.
The arm moves in the x-y plane, joint 1 is at the origin, every joint turns about +z and
q = 0 stretches the arm along +x. Link i is a uniform bar of mass m_i [kg] and length
l_i [m], its centre of mass at l_i / 2 and its inertia about the centre I_i = m_i l_i^2 / 12.
Gravity, when present, has magnitude g [m/s^2] along -y, i.e. in the plane of motion.

Dynamics (paper eq. 1): M(q) q_dd + n(q, q_d) = tau, n = C(q, q_d) q_d + F q_d + g(q).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def _bars(m: Sequence[float], l: Sequence[float]) -> tuple[float, ...]:
    """Return (m1, m2, l1, l2, c1, c2, I1, I2): masses, lengths, COM distances, inertias."""
    m1, m2 = float(m[0]), float(m[1])
    l1, l2 = float(l[0]), float(l[1])
    return m1, m2, l1, l2, l1 / 2, l2 / 2, m1 * l1**2 / 12, m2 * l2**2 / 12


def mass_matrix(q: ArrayLike, m: Sequence[float], l: Sequence[float]) -> Array:
    """Joint-space inertia matrix M(q) of the 2-link arm, shape (2, 2) [kg m^2].

    With c_i = l_i / 2 and I_i = m_i l_i^2 / 12:
        M11 = I1 + I2 + m1 c1^2 + m2 (l1^2 + c2^2 + 2 l1 c2 cos q2)
        M12 = M21 = I2 + m2 (c2^2 + l1 c2 cos q2)
        M22 = I2 + m2 c2^2

    q: joint positions, shape (2,) [rad]; m: masses (2,) [kg]; l: lengths (2,) [m].
    """
    m1, m2, l1, l2, c1, c2, i1, i2 = _bars(m, l)
    cos2 = np.cos(np.asarray(q, dtype=float)[1])
    m11 = i1 + i2 + m1 * c1**2 + m2 * (l1**2 + c2**2 + 2 * l1 * c2 * cos2)
    m12 = i2 + m2 * (c2**2 + l1 * c2 * cos2)
    m22 = i2 + m2 * c2**2
    return np.array([[m11, m12], [m12, m22]])


def nonlinear_effects(
    q: ArrayLike,
    v: ArrayLike,
    m: Sequence[float],
    l: Sequence[float],
    F: float | ArrayLike = 0.0,
    g: float = 0.0,
) -> Array:
    """Nonlinear effects n(q, v) = C(q, v) v + F v + g(q) of the 2-link arm, shape (2,) [N m].

    With h = m2 l1 c2 sin q2:
        C(q, v) v = [-h (2 v1 v2 + v2^2), h v1^2]
        g(q) = g [(m1 c1 + m2 l1) cos q1 + m2 c2 cos(q1 + q2), m2 c2 cos(q1 + q2)]
    (gravity along -y, so the potential energy is sum_i m_i g y_ci).

    q: joint positions (2,) [rad]; v: joint velocities (2,) [rad/s]; m: masses (2,) [kg];
    l: lengths (2,) [m]; F: viscous friction, scalar or per joint (2,) [N m s/rad];
    g: gravity magnitude along -y [m/s^2], 0 for no gravity.
    """
    m1, m2, l1, l2, c1, c2, _, _ = _bars(m, l)
    q1, q2 = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    h = m2 * l1 * c2 * np.sin(q2)
    coriolis = np.array([-h * (2 * v[0] * v[1] + v[1] ** 2), h * v[0] ** 2])
    gravity = g * np.array(
        [(m1 * c1 + m2 * l1) * np.cos(q1) + m2 * c2 * np.cos(q1 + q2), m2 * c2 * np.cos(q1 + q2)]
    )
    return coriolis + np.asarray(F, dtype=float) * v + gravity


def forward_dynamics(
    q: ArrayLike,
    v: ArrayLike,
    tau: ArrayLike,
    m: Sequence[float],
    l: Sequence[float],
    F: float | ArrayLike = 0.0,
    g: float = 0.0,
) -> Array:
    """Joint accelerations a = M(q)^-1 (tau - n(q, v)) of the 2-link arm, shape (2,) [rad/s^2].

    tau: joint torques (2,) [N m]; the other arguments as in `nonlinear_effects`.
    """
    rhs = np.asarray(tau, dtype=float) - nonlinear_effects(q, v, m, l, F, g)
    return np.linalg.solve(mass_matrix(q, m, l), rhs)


def _absolute_angles(q: ArrayLike) -> Array:
    """Absolute link angles s_i = q_1 + ... + q_i, shape (n,) [rad]."""
    return np.cumsum(np.asarray(q, dtype=float))


def tip_position(q: ArrayLike, l: Sequence[float]) -> Array:
    """Tip position h(q) = sum_i l_i [cos s_i, sin s_i] of an n-link arm, shape (2,) [m].

    s_i = q_1 + ... + q_i. q: joint positions (n,) [rad]; l: link lengths (n,) [m].
    """
    s = _absolute_angles(q)
    lengths = np.asarray(l, dtype=float)
    return np.array([lengths @ np.cos(s), lengths @ np.sin(s)])


def jacobian(q: ArrayLike, l: Sequence[float]) -> Array:
    """Tip Jacobian J(q) = dh/dq of an n-link arm, shape (2, n) [m/rad].

    Column j: J[:, j] = sum_{i >= j} l_i [-sin s_i, cos s_i].
    """
    s = _absolute_angles(q)
    lengths = np.asarray(l, dtype=float)
    terms = lengths * np.array([-np.sin(s), np.cos(s)])  # (2, n): term of link i
    return np.cumsum(terms[:, ::-1], axis=1)[:, ::-1]  # sums over i >= j


def jacobian_dot(q: ArrayLike, v: ArrayLike, l: Sequence[float]) -> Array:
    """Time derivative of the tip Jacobian along v, dJ/dt, shape (2, n) [m/(rad s)].

    Column j: J_dot[:, j] = -sum_{i >= j} l_i s_dot_i [cos s_i, sin s_i],
    with s_dot_i = v_1 + ... + v_i. v: joint velocities (n,) [rad/s].
    """
    s = _absolute_angles(q)
    s_dot = _absolute_angles(v)
    lengths = np.asarray(l, dtype=float)
    terms = -lengths * s_dot * np.array([np.cos(s), np.sin(s)])
    return np.cumsum(terms[:, ::-1], axis=1)[:, ::-1]
