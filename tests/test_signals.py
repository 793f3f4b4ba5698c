"""The numpy signal tools match scipy, their oracle: the not-a-knot cubic spline, the
Savitzky-Golay derivative with polynomial edges, and the valid cross-correlation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicHermiteSpline
from scipy.interpolate import CubicSpline as ScipySpline
from scipy.signal import correlate, savgol_filter

from ilc_pin.io import signals
from ilc_pin.io.signals import (CubicHermite, CubicSpline, correlate_valid, linear_recurrence,
                                savgol_derivative)

RATE = 500.0


def jittered(n: int, seed: int = 0) -> np.ndarray:
    """n log stamps [s] at RATE with +-0.4 periods of jitter."""
    rng = np.random.default_rng(seed)
    return (np.arange(n) + rng.uniform(-0.4, 0.4, n)) / RATE


def motion(t: np.ndarray, channels: int = 7, seed: int = 0) -> np.ndarray:
    """A smooth joint motion [rad] plus 1e-4 rad of measurement noise, (len(t), channels)."""
    rng = np.random.default_rng(seed)
    q = 0.3 * np.sin(np.pi * t[:, None] * np.arange(1, channels + 1) / channels)
    return q + rng.normal(0.0, 1e-4, q.shape)


def assert_close(actual: np.ndarray, expected: np.ndarray, rel: float) -> None:
    scale = np.nanmax(np.abs(expected))
    np.testing.assert_allclose(actual, expected, rtol=0, atol=rel * scale, equal_nan=True)


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6, 50, 1200])
def test_the_spline_matches_scipy_on_jittered_knots_inside_and_beyond_them(n):
    t = jittered(n, seed=n)
    y = motion(t, seed=n)
    x = np.concatenate([np.linspace(t[0] - 0.01, t[-1] + 0.01, 777), t])
    assert_close(CubicSpline(t, y)(x), ScipySpline(t, y, axis=0)(x), 1e-12)


def test_the_spline_on_a_uniform_grid_matches_scipy_for_every_channel_shape():
    t = np.arange(400) / RATE
    y = motion(t).reshape(400, 7, 1) * np.array([1.0, -2.0])
    x = np.linspace(0.0, t[-1], 999)
    assert CubicSpline(t, y)(x).shape == (999, 7, 2)
    assert_close(CubicSpline(t, y)(x), ScipySpline(t, y, axis=0)(x), 1e-12)
    assert_close(CubicSpline(t, y[:, 0, 0])(x), ScipySpline(t, y[:, 0, 0])(x), 1e-12)


def test_the_spline_reproduces_cubics_and_its_short_forms_are_a_parabola_and_a_line():
    t = jittered(30)
    c = np.array([2.0, -1.0, 0.5, 0.25])
    x = np.linspace(t[0] - 0.01, t[-1] + 0.01, 101)
    assert_close(CubicSpline(t, np.polyval(c, t))(x), np.polyval(c, x), 1e-12)
    assert_close(CubicSpline(t[:3], np.polyval(c[1:], t[:3]))(x), np.polyval(c[1:], x), 1e-12)
    assert_close(CubicSpline(t[:2], np.polyval(c[2:], t[:2]))(x), np.polyval(c[2:], x), 1e-12)


def test_non_finite_values_are_refused_and_a_nan_time_reads_nan_as_in_scipy():
    t = jittered(40)
    y = motion(t, 3)
    x = np.array([0.01, np.nan])
    assert_close(CubicSpline(t, y)(x), ScipySpline(t, y, axis=0)(x), 1e-12)
    assert np.isnan(CubicSpline(t, y)(x)[1]).all()
    y[17, 1] = np.nan
    with pytest.raises(ValueError, match="finite"):
        ScipySpline(t, y, axis=0)
    with pytest.raises(ValueError, match="finite"):
        CubicSpline(t, y)


@pytest.mark.parametrize("n", [2, 3, 300])
def test_the_hermite_cubic_and_its_derivative_match_scipy(n):
    t = jittered(n, seed=n)
    y, dydx = motion(t, seed=n), motion(t, seed=n + 1)
    x = np.linspace(t[0] - 0.01, t[-1] + 0.01, 555)
    theirs = CubicHermiteSpline(t, y, dydx, axis=0)
    for nu in (0, 1):
        assert_close(CubicHermite(t, y, dydx)(x, nu), theirs(x, nu), 1e-12)


def test_knots_that_do_not_increase_are_refused():
    with pytest.raises(ValueError, match="strictly increasing"):
        CubicSpline(np.array([0.0, 1.0, 1.0, 2.0]), np.zeros(4))
    with pytest.raises(ValueError, match="n >= 2"):
        CubicSpline(np.array([0.0]), np.zeros(1))


@pytest.mark.parametrize("n", [1, 2, 3, 10, 17, 1000])
def test_the_blocked_recurrence_matches_the_obvious_loop(n):
    rng = np.random.default_rng(n)
    a, p = rng.uniform(-0.9, 0.9, n), rng.normal(size=(n, 3))
    y = np.empty_like(p)
    y[0] = p[0]
    for i in range(1, n):
        y[i] = a[i] * y[i - 1] + p[i]
    assert_close(linear_recurrence(a, p), y, 1e-13)


@pytest.mark.parametrize(("window", "order"), [(3, 2), (5, 2), (11, 2), (11, 3), (21, 3),
                                                (9, 4), (11, 5)])
@pytest.mark.parametrize("n", [None, 1200])
def test_the_savitzky_golay_derivative_matches_scipy_interp_mode(window, order, n):
    """None: a log exactly one window long (the edge fits meet in the middle). Longer
    windows of high order: the next test (scipy's unscaled fit loses digits there)."""
    t = jittered(n or window)
    q = motion(t)
    expected = savgol_filter(q, window, order, deriv=1, delta=1 / RATE, axis=0, mode="interp")
    assert_close(savgol_derivative(q, window, order, 1 / RATE), expected, 1e-12)


@pytest.mark.parametrize(("window", "order"), [(41, 5), (51, 3), (101, 2)])
def test_the_savitzky_golay_derivative_is_exact_for_polynomials_of_its_order(window, order):
    """Long windows, where scipy's own unscaled fit loses digits (1e-10 at 41, order 5)."""
    t = np.arange(500) / RATE - 0.5
    c = np.random.default_rng(order).normal(size=order + 1)
    dq = np.polyval(np.polyder(c), t)
    ours = savgol_derivative(np.polyval(c, t)[:, None], window, order, 1 / RATE)[:, 0]
    assert_close(ours, dq, 1e-12)


def test_a_savitzky_golay_window_longer_than_the_signal_or_even_is_refused():
    with pytest.raises(ValueError, match="window"):
        savgol_derivative(np.zeros((10, 2)), 11, 2, 0.002)
    with pytest.raises(ValueError, match="odd"):
        savgol_derivative(np.zeros((10, 2)), 4, 2, 0.002)


@pytest.mark.parametrize(("K", "N"), [(10, 10), (2100, 2001), (5000, 2001)])
def test_the_valid_cross_correlation_matches_scipy_directly_and_by_fft(K, N):
    rng = np.random.default_rng(K)
    x, r = rng.normal(size=(K, 7)), rng.normal(size=(N, 7))
    expected = np.stack([correlate(x[:, i], r[:, i], mode="valid") for i in range(7)], axis=1)
    assert ((K - N + 1) * N > signals.DIRECT_CORRELATION_MAX) == (K == 5000)  # both paths
    assert_close(correlate_valid(x, r), expected, 1e-12)


@pytest.mark.parametrize(("order", "cutoff", "rate", "n"), [
    (4, 100.0, 500.0, 1200),  # anti-aliasing for a 250 Hz grid (0.4 x its rate)
    (2, 20.0, 1000.0, 2300),  # the UR5 MuJoCo walk-through's measurement.lowpass_hz
    (1, 20.0, 1000.0, 500), (3, 20.0, 1000.0, 500), (5, 5.0, 1000.0, 2000),
    (8, 200.0, 500.0, 300), (2, 20.0, 1000.0, 10)])
def test_the_zero_phase_butterworth_matches_scipy_butter_and_sosfiltfilt(order, cutoff, rate, n):
    from scipy.signal import butter, sosfiltfilt

    x = 1.0 + motion(np.arange(n) / rate)
    sos = butter(order, cutoff, fs=rate, output="sos")
    ours = signals.Butterworth(order, cutoff, rate)
    assert ours.sections == len(sos)
    assert_close(ours.filtfilt(x), sosfiltfilt(sos, x, axis=0), 1e-12)
    assert_close(ours.filtfilt(x[:, 0]), sosfiltfilt(sos, x[:, 0]), 1e-12)


def test_the_butterworth_refuses_a_signal_no_longer_than_its_padding_as_scipy_does():
    from scipy.signal import butter, sosfiltfilt

    x = np.ones((9, 2))
    with pytest.raises(ValueError, match="padlen"):
        sosfiltfilt(butter(2, 20.0, fs=1000.0, output="sos"), x, axis=0)
    with pytest.raises(ValueError, match="more than 9 samples"):
        signals.Butterworth(2, 20.0, 1000.0).filtfilt(x)
    with pytest.raises(ValueError, match="cut-off"):
        signals.Butterworth(2, 500.0, 1000.0)
