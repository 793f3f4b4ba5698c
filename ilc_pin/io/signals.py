"""The few signal-processing tools measured trials and the Q-filter need, in numpy alone.

They are the textbook definitions scipy implements (tests compare against scipy itself):
importing scipy.interpolate and scipy.signal takes more than half a second, which a robot
user would wait in every `ilc-pin step` between two trials. Arrays are time-major: axis 0 is time, any
further axes are channels, all filtered or interpolated at once.

- `CubicSpline`: the not-a-knot cubic spline through (t_k, y_k), read at any times;
  `CubicHermite`: the piecewise cubic through given values and slopes.
- `savgol_derivative`: the Savitzky-Golay first derivative, polynomial fits at the edges.
- `correlate_valid`: the cross-correlation of a long signal with a short one, valid part.
- `Butterworth`: a digital Butterworth low-pass, run forward and backward (zero phase).
"""

from __future__ import annotations

import math

import numpy as np

#: Above this many multiply-adds a correlation is computed by FFT instead of directly.
DIRECT_CORRELATION_MAX = 2_000_000


class CubicHermite:
    """The piecewise cubic through (t_k, y_k) with slopes dydx_k (scipy's
    CubicHermiteSpline), read at any times; extrapolated by the end pieces.

    t: (n,) strictly increasing knots [s], n >= 2; y, dydx: (n, ...) values and slopes.
    """

    def __init__(self, t: np.ndarray, y: np.ndarray, dydx: np.ndarray) -> None:
        t, y = _knots(t, y)
        s = np.asarray(dydx, dtype=float)
        if s.shape != y.shape:
            raise ValueError(f"the slopes have shape {s.shape}, the values {y.shape}")
        dxr, slope = _secants(t, y)
        c3 = (s[:-1] + s[1:] - 2 * slope) / dxr
        self.t = t
        self.c = np.stack([c3 / dxr, (slope - s[:-1]) / dxr - c3, s[:-1], y[:-1]])

    def __call__(self, x: np.ndarray, nu: int = 0) -> np.ndarray:
        """The cubic (nu = 0) or its first derivative (nu = 1) at times x (m,) [s]: shape
        (m, ...); NaN where x is NaN."""
        x = np.asarray(x, dtype=float)
        i = np.clip(np.searchsorted(self.t, x, side="right") - 1, 0, len(self.t) - 2)
        d = (x - self.t[i]).reshape(x.shape + (1,) * (self.c.ndim - 2))
        c = self.c[:, i]
        if nu == 1:
            return c[2] + 2 * c[1] * d + 3 * c[0] * (d * d)
        if nu != 0:
            raise ValueError(f"nu must be 0 or 1, got {nu}")
        z = d  # the powers summed as scipy's PPoly sums them, for the same rounding
        out = c[3] + c[2] * z
        z = z * d
        out = out + c[1] * z
        return out + c[0] * (z * d)


class CubicSpline(CubicHermite):
    """The not-a-knot cubic spline through (t_k, y_k), k = 0 .. n-1 (scipy's CubicSpline
    with its defaults): twice continuously differentiable, with a continuous third
    derivative at t_1 and t_{n-2}; a parabola through 3 points, a line through 2.
    Extrapolated by the end pieces.

    t: (n,) strictly increasing knots [s]; y: (n, ...) finite values.
    """

    def __init__(self, t: np.ndarray, y: np.ndarray) -> None:
        t, y = _knots(t, y)
        super().__init__(t, y, _not_a_knot_slopes(t, y))


def _knots(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or len(t) < 2 or y.shape[:1] != t.shape:
        raise ValueError(f"need n >= 2 knots t (n,) and values y (n, ...), got "
                         f"{t.shape} and {y.shape}")
    if not np.isfinite(y).all():
        raise ValueError("the values y must be finite")
    if not np.all(np.diff(t) > 0):
        raise ValueError("the knots t must be strictly increasing")
    return t, y


def _secants(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The knot spacings, shaped to broadcast against y, and the secant slopes."""
    dxr = np.diff(t).reshape((-1,) + (1,) * (y.ndim - 1))
    return dxr, np.diff(y, axis=0) / dxr


def _not_a_knot_slopes(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The spline's first derivative at the knots, (n, ...): the not-a-knot system."""
    n, dx = len(t), np.diff(t)
    dxr, slope = _secants(t, y)
    if n == 2:
        return np.concatenate([slope, slope])
    if n == 3:
        A = np.array([[1.0, 1.0, 0.0], [dx[1], 2 * (dx[0] + dx[1]), dx[0]], [0.0, 1.0, 1.0]])
        b = np.stack([2 * slope[0], 3 * (dxr[0] * slope[1] + dxr[1] * slope[0]), 2 * slope[1]])
        return np.linalg.solve(A, b.reshape(3, -1)).reshape(b.shape)
    lower, diag, upper = np.zeros(n), np.empty(n), np.zeros(n)
    diag[1:-1] = 2 * (dx[:-1] + dx[1:])
    lower[1:-1] = dx[1:]
    upper[1:-1] = dx[:-1]
    b = np.empty((n,) + slope.shape[1:])
    b[1:-1] = 3 * (dxr[1:] * slope[:-1] + dxr[:-1] * slope[1:])
    d = t[2] - t[0]
    diag[0], upper[0] = dx[1], d
    b[0] = ((dxr[0] + 2 * d) * dxr[1] * slope[0] + dxr[0] ** 2 * slope[1]) / d
    d = t[-1] - t[-3]
    diag[-1], lower[-1] = dx[-2], d
    b[-1] = (dxr[-1] ** 2 * slope[-2] + (2 * d + dxr[-1]) * dxr[-2] * slope[-1]) / d
    return _tridiagonal(lower, diag, upper, b)


def _tridiagonal(lower: np.ndarray, diag: np.ndarray, upper: np.ndarray,
                 b: np.ndarray) -> np.ndarray:
    """x with lower_i x_{i-1} + diag_i x_i + upper_i x_{i+1} = b_i, by elimination without
    pivoting (stable for the spline's system: after its first row it is diagonally
    dominant). b: (n, ...), every channel solved at once."""
    n = len(diag)
    den, ratio = [0.0] * n, [0.0] * n  # ratio_i = upper_i / den_i
    lo, di, up = lower.tolist(), diag.tolist(), upper.tolist()
    den[0] = di[0]
    ratio[0] = up[0] / den[0]
    for i in range(1, n):
        den[i] = di[i] - lo[i] * ratio[i - 1]
        ratio[i] = up[i] / den[i]
    den_, ratio_ = np.array(den), np.array(ratio)
    shape = (-1,) + (1,) * (b.ndim - 1)
    forward = linear_recurrence(-(lower / den_), b / den_.reshape(shape))
    return linear_recurrence(-ratio_[::-1], forward[::-1])[::-1]


def linear_recurrence(a: np.ndarray, p: np.ndarray) -> np.ndarray:
    """y with y_0 = p_0 and y_i = a_i y_{i-1} + p_i (a: (n,), p: (n, ...)).

    Solved in blocks of about sqrt(n) samples, every block at once from a zero start, then
    each block corrected by the previous block's last value times the block's running
    product of a: about 2 sqrt(n) numpy operations instead of n.
    """
    n = len(p)
    B = max(1, math.isqrt(n))
    nb = -(-n // B)
    rest = p.shape[1:]
    A = np.zeros(nb * B, dtype=a.dtype)
    A[:n] = a
    A = A.reshape(nb, B)
    Y = np.zeros((nb * B,) + rest, dtype=np.result_type(a, p))
    Y[:n] = p
    Y = Y.reshape((nb, B) + rest)
    G = np.empty((nb, B), dtype=a.dtype)  # G[b, i]: how y[b, i] depends on the value before b
    G[:, 0] = A[:, 0]
    col = (slice(None),) + (None,) * len(rest)
    for i in range(1, B):
        Y[:, i] += A[:, i][col] * Y[:, i - 1]
        G[:, i] = A[:, i] * G[:, i - 1]
    for k in range(1, nb):
        Y[k] += G[k][col] * Y[k - 1, -1]
    return Y.reshape((nb * B,) + rest)[:n]


def savgol_derivative(x: np.ndarray, window: int, order: int, delta: float) -> np.ndarray:
    """dx/dt along axis 0 by Savitzky-Golay (scipy's savgol_filter(x, window, order,
    deriv=1, delta=delta, axis=0, mode="interp")): at each sample the slope of the
    least-squares polynomial of `order` through the centred `window` samples; in the first
    and last window // 2 samples, the slope of the polynomial fitted to the first (last)
    `window` samples. x: (n, ...) with n >= window; delta: sample period [s]; window odd."""
    x = np.asarray(x, dtype=float)
    n = len(x)
    if not (0 <= order < window <= n and window % 2 == 1):
        raise ValueError(f"need 0 <= order < window <= len(x), window odd, got order "
                         f"{order}, window {window}, {n} samples")
    if order < 1:
        return np.zeros_like(x)
    half = window // 2
    # positions scaled to [-1, 1] keep the fit well conditioned for long windows
    powers = (np.arange(-half, half + 1) / half) ** np.arange(order + 1)[:, None]
    rhs = np.zeros(order + 1)
    rhs[1] = 1.0 / (half * delta)
    w = np.linalg.lstsq(powers, rhs, rcond=None)[0]  # weight of x[k + j], j = -half .. half
    w = 0.5 * (w[half + 1:] - w[half - 1::-1])  # odd: w_j = -w_{-j}, j = 1 .. half
    y = np.zeros_like(x)
    inner = slice(half, n - half)
    y[inner] = sum(w[j - 1] * (x[half + j:n - half + j] - x[half - j:n - half - j])
                   for j in range(1, half + 1))
    flat = x.reshape(n, -1)
    for start, sl in ((0, slice(0, half)), (n - window, slice(n - half, n))):
        coef = np.polyfit(np.arange(window, dtype=float), flat[start:start + window], order)
        coef = coef[:-1] * np.arange(order, 0, -1, dtype=float)[:, None]
        at = np.arange(sl.start - start, sl.stop - start, dtype=float)[:, None]
        y[sl] = (np.polyval(coef, at) / delta).reshape((len(at),) + x.shape[1:])
    return y


def correlate_valid(x: np.ndarray, r: np.ndarray) -> np.ndarray:
    """c_j = sum_k x_{j+k} r_k for j = 0 .. len(x) - len(r), per channel (scipy's
    correlate(x[:, i], r[:, i], mode="valid")). x: (K, ...), r: (N, ...), K >= N."""
    x, r = np.asarray(x, dtype=float), np.asarray(r, dtype=float)
    K, N = len(x), len(r)
    if N > K or x.shape[1:] != r.shape[1:]:
        raise ValueError(f"need len(r) <= len(x) and the same channels, got {x.shape} and "
                         f"{r.shape}")
    if (K - N + 1) * N <= DIRECT_CORRELATION_MAX:
        xs, rs = x.reshape(K, -1), r.reshape(N, -1)
        out = np.stack([np.correlate(xs[:, i], rs[:, i], mode="valid")
                        for i in range(xs.shape[1])], axis=1)
        return out.reshape((K - N + 1,) + x.shape[1:])
    size = 1 << (K - 1).bit_length()  # >= K: the valid lags never wrap around
    spectrum = np.fft.rfft(x, size, axis=0) * np.conj(np.fft.rfft(r, size, axis=0))
    return np.fft.irfft(spectrum, size, axis=0)[:K - N + 1]


class Butterworth:
    """The digital Butterworth low-pass of `order` with cut-off `cutoff_hz` at `rate_hz`
    (scipy's butter(order, cutoff_hz, fs=rate_hz): the analog prototype's poles, the
    cut-off pre-warped, the bilinear transform), run forward and backward for zero phase
    (scipy's sosfiltfilt with its defaults: the signal extended at each end by `padlen`
    samples reflected about its end value, each pass started in the steady state for its
    first sample)."""

    def __init__(self, order: int, cutoff_hz: float, rate_hz: float) -> None:
        if not (order >= 1 and 0 < cutoff_hz < 0.5 * rate_hz):
            raise ValueError(f"need order >= 1 and 0 < cut-off < rate / 2, got order {order}, "
                             f"cut-off {cutoff_hz} Hz at {rate_hz} Hz")
        warped = 4.0 * math.tan(math.pi * cutoff_hz / rate_hz)
        m = np.arange(1 - order, order, 2)
        analog = -warped * np.exp(1j * np.pi * m / (2 * order))
        self.poles = (4.0 + analog) / (4.0 - analog)
        gain = warped ** order * np.real(1.0 / np.prod(4.0 - analog))
        #: H(1), the DC gain (1 up to rounding): zeros at z = -1, the gain above
        self.dc = float(np.real(gain * 2.0 ** order / np.prod(1.0 - self.poles)))
        self.order = order
        self.sections = (order + 1) // 2  # second-order sections, as scipy counts them
        self.padlen = 3 * (2 * self.sections + 1 - order % 2)

    def filtfilt(self, x: np.ndarray) -> np.ndarray:
        """x (n, ...) filtered along axis 0 forward and backward; n > padlen."""
        x = np.asarray(x, dtype=float)
        e = self.padlen
        if len(x) <= e:
            raise ValueError(f"the signal needs more than {e} samples, got {len(x)}")
        ext = np.concatenate([2 * x[0] - x[e:0:-1], x, 2 * x[-1] - x[-2:-e - 2:-1]])
        y = self._from_steady_state(ext)
        y = self._from_steady_state(y[::-1])[::-1]
        return y[e:len(y) - e]

    def _from_steady_state(self, x: np.ndarray) -> np.ndarray:
        """The filter's response to x started in its steady state for x[0]: by linearity,
        H(1) x[0] plus its response to x - x[0] from rest."""
        w = (x - x[0]).astype(complex)
        for p in self.poles:  # first-order sections (1 + 1/z) / (1 - p/z), unit DC gain
            v = w.copy()
            v[1:] += w[:-1]
            w = linear_recurrence(np.full(len(v), p), v * (0.5 * (1.0 - p)))
        return self.dc * (x[0] + w.real)
