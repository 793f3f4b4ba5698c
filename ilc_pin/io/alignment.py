"""Put a measured log on the trial's time grid: find the start, estimate the delay, resample.

What "aligned" means: sample k of the aligned trial is the log at log time
`start + t_k`, where `start` is the log time at which the command started (t = 0 of the
trial). The learner thus sees the robot's motion as it happened after the command began, a
delay included: a dead time of a few samples is part of the plant, and ILC learns through
it. The delay d (the log's lag behind the command: measured(start + t + d) ~ q_ref(t),
d >= 0 when the log lags) is estimated and reported, not hidden. `compensate_delay` reads the
log at `start + d + t_k` instead, for a delay known to be in the measurement only.

A known logging latency L (`measurement.latency`, from the robot's documentation: a
sample stamped t shows the arm at t - L) is taken out: the log is read at
`start + L + t_k`, and a delay estimated is what remains beyond L.

When the log does not say when the command started (`start: auto` without command stamps),
the start is found by matching the measured motion with the expected one (q_pred, the
learner's prediction of the trial, when given, else the reference q_ref: then the robot's
tracking lag counts as a later start); a start and a delay cannot then be told apart, so
the start found includes the delay and any latency (`delay_identified` is False; the
latency is not added again). A J computed from such a trial, or from one read at a delay
estimated from the motion (`compensate_delay`), is relative to a start found from the
motion (`Alignment.start_from_motion`): it says how well the motion matches the reference
once shifted to fit best, which hides any lag of the arm (docs/guide/measurement-timing.md).

Resampling: the log (any rate, jittered stamps) is interpolated onto a uniform grid at its
median rate by a cubic spline through its samples; on that grid an optional zero-phase
low-pass (`lowpass_hz`) and, when the trial's grid is coarser than the log, an anti-aliasing
zero-phase Butterworth low-pass at 0.4 x the grid rate (order 4, applied forward and
backward) are applied; the result is read at the grid times by a cubic spline. Velocity
missing from the log is estimated from the (filtered) positions by a Savitzky-Golay
derivative: a least-squares polynomial fit over a centred window, zero phase, exact for
polynomials up to its order, whose noise falls with the window length.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import asdict, dataclass

import numpy as np
from ilc_pin.config.sections import MeasurementCfg
from ilc_pin.errors import MeasuredDataError, cut
from ilc_pin.io.measured import MeasuredLog
from ilc_pin.io.signals import Butterworth, CubicSpline, correlate_valid, savgol_derivative

log = logging.getLogger(__name__)

#: Anti-aliasing cut-off as a fraction of the grid's sample rate, and the filter's order.
ANTIALIAS_FRACTION = 0.4
ANTIALIAS_ORDER = 4
#: A gap between two log samples longer than this many median periods, inside the trial
#: window, is an error: interpolating across it would invent the motion.
MAX_GAP_PERIODS = 10
#: A log whose median sample spacing is more than this many steps of the trial's grid is
#: refused: the resampling would invent more than this many grid samples between two
#: measured ones (a 5 Hz log for a 1 kHz trial; 100 Hz is the slowest for 1 kHz).
MAX_SPACING_STEPS = 10
#: A log may span at most this many times its sample count in median periods (pauses
#: longer in total are refused: resampling them would cost more than the log itself).
MAX_SPAN_FACTOR = 4
#: Seconds of log kept on each side of the trial window (beyond max_delay) when a long
#: log with a known start is cut to the trial: room for the filters' edge transients.
CROP_MARGIN_S = 1.0


@dataclass(frozen=True)
class Alignment:
    """How a log was put on the trial grid (stored per trial by the session).

    start [s]: log time of t = 0; delay [s]: estimated constant lag of the log behind the
    command (>= 0: the log lags; 0 when not estimated); method: start_time, command_stamps,
    cross_correlation or first_sample; log_rate_hz: median sample rate of the log; velocity:
    "measured" or "estimated (<differentiator>)"; delay_identified: the delay could be told
    apart from the start; delay_compensated: the data were read at start + delay + t;
    antialias_hz / lowpass_hz: zero-phase low-pass cut-offs applied (None: none);
    residual_rms [rad]: RMS of measured minus q_ref on the grid (a check of the match);
    latency [s]: the known logging latency taken out (the data were read at start +
    latency + t); start_from_motion: the time at which the data were read was found by
    matching the motion (a start found by cross-correlation, or a compensated delay
    estimated from the motion), so a J of the trial is relative to that start.
    """

    start: float
    delay: float
    method: str
    log_rate_hz: float
    velocity: str
    delay_identified: bool = True
    delay_compensated: bool = False
    antialias_hz: float | None = None
    lowpass_hz: float | None = None
    residual_rms: float = float("nan")
    latency: float = 0.0
    start_from_motion: bool = False

    def to_dict(self) -> dict:
        """Plain JSON-able data."""
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v)
                for k, v in asdict(self).items()}


def align(log_: MeasuredLog, t: np.ndarray, q_ref: np.ndarray, cfg: MeasurementCfg,
          command_t0: float | None = None, q_pred: np.ndarray | None = None
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, Alignment]:
    """The log on the trial grid: q (N+1, nv) [rad], v (N+1, nv) [rad/s], u (N, nv) or None,
    and the Alignment found.

    t: the trial's grid (N+1,) [s], uniform, from 0; q_ref: (N+1, nv) joint reference of the
    trial (the motion matched to find the start or the delay when q_pred is None);
    command_t0: log time [s] at which the command started (overrides the log's own);
    q_pred: (N+1, nv) the learner's prediction of this trial's motion: the delay estimated
    against it is the dead time, free of the tracking lag that q_ref would include.
    MeasuredDataError when the log does not cover the trial window (saying how much is
    missing) or the settings do not fit the log.
    """
    t = np.asarray(t, dtype=float)
    nv = log_.q.shape[1]
    if t.ndim != 1 or len(t) < 2:
        raise MeasuredDataError(f"the trial grid needs at least 2 times, got shape {t.shape}")
    for name, a in (("q_ref", q_ref), ("q_pred", q_pred)):
        if a is not None and np.shape(a) != (len(t), nv):
            raise MeasuredDataError(f"{name} has shape {np.shape(a)}, expected ({len(t)}, {nv})")
    dT, t = float(t[1] - t[0]), t - t[0]
    _check_rate(log_, dT)
    try:  # overflow shows as non-finite results, checked in _align
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            return _align(log_, t, dT, q_ref, cfg, command_t0, q_pred)
    except (ValueError, FloatingPointError, ZeroDivisionError, np.linalg.LinAlgError) as exc:
        raise MeasuredDataError(
            f"{_src(log_)}: the log cannot be resampled onto the trial's grid "
            f"({cut(' '.join(str(exc).split()), 160)}); check its values and time stamps "
            "(docs/measured-data.md).") from None


def _align(log_: MeasuredLog, t: np.ndarray, dT: float, q_ref: np.ndarray,
           cfg: MeasurementCfg, command_t0: float | None, q_pred: np.ndarray | None
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, Alignment]:
    command_t0 = log_.command_t0 if command_t0 is None else command_t0
    rate, first = log_.rate_hz, float(log_.t[0])
    log_ = _cropped(log_, cfg, command_t0, float(t[-1]))
    origin = float(log_.t[0])  # computed in time since the first sample: Unix-time stamps
    local = dataclasses.replace(log_, t=log_.t - origin)  # keep their sub-microsecond detail
    ahead = (origin - first) * rate  # the whole log's grid, continued into the cut log
    phase = (np.ceil(ahead - 1e-9) - ahead) / rate
    uniform = _Uniform(local, cfg, dT, rate, phase)
    target = q_ref if q_pred is None else q_pred
    s, delay, method = _locate(log_, uniform, target, t, cfg, command_t0)
    identified = method != "cross_correlation"
    latency = (cfg.latency or 0.0) if identified else 0.0  # a found start includes it
    compensated = bool(cfg.compensate_delay and identified)
    shift = latency + (delay if compensated else 0.0)
    tau = s + shift + t
    _check_cover(log_, origin + s + shift, float(t[-1]), _hint(method))
    _check_gaps(local, tau[0], tau[-1], origin)
    q = uniform.q(tau)
    v = uniform.v(tau)
    u = None if uniform.u is None else uniform.u(tau[:-1])  # a logger's lag is in u too
    for name, a in (("q", q), ("v", v), ("u", u)):
        if a is not None and not np.isfinite(a).all():
            raise MeasuredDataError(
                f"{_src(log_)}: the log's {name} resampled onto the trial's grid is "
                "not finite (its values are too large or too irregular to interpolate); "
                "check the logger's units and the samples.")
    residual = float(np.sqrt(np.mean((q - q_ref) ** 2)))
    from_motion = not identified or (compensated and delay != 0.0)
    return q, v, u, Alignment(origin + s, delay, method, rate, uniform.velocity,
                              identified, compensated, uniform.antialias_hz, cfg.lowpass_hz,
                              residual, latency, from_motion)


def _cropped(log_: MeasuredLog, cfg: MeasurementCfg, command_t0: float | None,
             T: float) -> MeasuredLog:
    """The log cut to the trial window (start +- max_delay, then CROP_MARGIN_S more on each
    side) when the start is known and the log is much longer: a long log then costs the
    resampling no more than a short one. A start found by matching needs the whole log."""
    start, method = _start(log_, cfg, command_t0)
    if method == "cross_correlation":
        return log_
    margin = cfg.max_delay + max(CROP_MARGIN_S, 200.0 / log_.rate_hz)
    lo = int(np.searchsorted(log_.t, start - margin)) - 1
    hi = int(np.searchsorted(log_.t, start + (cfg.latency or 0.0) + T + margin)) + 1
    lo, hi = max(lo, 0), min(hi, len(log_.t))
    if hi - lo < 0.5 * len(log_.t) and hi - lo >= 2:
        return dataclasses.replace(log_, t=log_.t[lo:hi], q=log_.q[lo:hi],
                                   v=None if log_.v is None else log_.v[lo:hi],
                                   u=None if log_.u is None else log_.u[lo:hi])
    return log_


def _locate(log_: MeasuredLog, uniform: "_Uniform", target: np.ndarray, t: np.ndarray,
            cfg: MeasurementCfg, command_t0: float | None) -> tuple[float, float, str]:
    """(start counted from the log's first sample [s], delay [s], method)."""
    origin, dT, T = float(log_.t[0]), float(t[1]), float(t[-1])
    start, method = _start(log_, cfg, command_t0)
    if method == "cross_correlation":
        _check_cover(log_, origin, T, "")
        end = float(log_.t[-1]) - origin - T
        return uniform.best_start(target, dT, 0.0, end), 0.0, method
    s = start - origin
    if not cfg.estimate_delay:
        return s, 0.0, method
    read = s + (cfg.latency or 0.0)  # the delay searched is what remains beyond the latency
    _check_cover(log_, origin + read, T, _hint(method))
    lo = max(read - cfg.max_delay, 0.0)
    hi = min(read + cfg.max_delay, float(log_.t[-1]) - origin - T)
    delay = uniform.best_start(target, dT, lo, max(lo, hi)) - read
    if cfg.max_delay > 0 and abs(abs(delay) - cfg.max_delay) < dT:
        log.warning("estimated delay %.4g s is at the search limit measurement.max_delay = "
                    "%.4g s; the motion may not match the reference", delay, cfg.max_delay)
    return s, float(delay), method


def _start(log_: MeasuredLog, cfg: MeasurementCfg, command_t0: float | None
           ) -> tuple[float, str]:
    if not isinstance(cfg.start, str):
        return float(cfg.start), "start_time"
    if cfg.start == "first_sample":
        return float(log_.t[0]), "first_sample"
    if command_t0 is not None:
        return float(command_t0), "command_stamps"
    if cfg.start == "command_stamps":
        raise MeasuredDataError(
            f"{_src(log_)}: measurement.start is 'command_stamps' but the log does not say when "
            "the command started (no command_t0); add it to the log (CSV: a first line "
            "'# command_t0: <log time [s]>', NPZ: an array command_t0), or set measurement.start "
            "to 'auto' (found from the motion) or to the start's log time [s]")
    return float("nan"), "cross_correlation"


def _hint(method: str) -> str:
    return {"start_time": " (check measurement.start)",
            "command_stamps": " (check the log's command_t0)",
            "first_sample": ""}.get(method, "")


def _check_cover(log_: MeasuredLog, start: float, T: float, hint: str) -> None:
    """MeasuredDataError unless the log covers [start, start + T] (half a log sample spare)."""
    tol = 0.5 / log_.rate_hz
    t0, t1 = float(log_.t[0]), float(log_.t[-1])
    early, late = t0 - start, start + T - t1
    if early <= tol and late <= tol:
        return
    parts = ([f"{early:.4g} s before its first sample"] if early > tol else []) + (
        [f"{late:.4g} s after its last sample"] if late > tol else [])
    raise MeasuredDataError(
        f"{_src(log_)}: the log is shorter than the trial: it covers log time {_time(t0)} to "
        f"{_time(t1)} s ({t1 - t0:.4g} s), but the trial window is {_time(start)} to "
        f"{_time(start + T)} s "
        f"(T = {T:.4g} s){hint}; {' and '.join(parts)} missing. Record the whole trial, from "
        "before the command starts until after it ends.")


def _time(x: float) -> str:
    """A log time [s] to the microsecond, also for Unix times (1765800000.3)."""
    return f"{x:.6f}".rstrip("0").rstrip(".")


def _src(log_: MeasuredLog) -> str:
    return cut(log_.source, 160)


def _check_rate(log_: MeasuredLog, dT: float) -> None:
    """MeasuredDataError if the log's median spacing exceeds MAX_SPACING_STEPS grid steps."""
    spacing = 1.0 / log_.rate_hz
    if spacing > MAX_SPACING_STEPS * dT * (1 + 1e-6):
        raise MeasuredDataError(
            f"{_src(log_)}: the log has {log_.rate_hz:.4g} samples per second (median "
            f"spacing {spacing * 1e3:.4g} ms), too slow for the trial's grid of "
            f"{1.0 / dT:.4g} Hz: a log may be at most {MAX_SPACING_STEPS} grid steps "
            f"({MAX_SPACING_STEPS * dT * 1e3:.4g} ms) between samples, else the resampling "
            f"invents the motion in between. Log at {1.0 / (MAX_SPACING_STEPS * dT):.4g} Hz "
            "or faster (ideally at the controller's rate).")


def _check_gaps(log_: MeasuredLog, t0: float, t1: float, origin: float) -> None:
    """MeasuredDataError if samples are missing for more than MAX_GAP_PERIODS inside [t0, t1]
    (log_.t, t0, t1 counted from `origin`, the log time of the first sample)."""
    period = 1.0 / log_.rate_hz
    gaps = np.diff(log_.t)
    inside = (log_.t[1:] > t0) & (log_.t[:-1] < t1) & (gaps > MAX_GAP_PERIODS * period)
    if inside.any():
        k = int(np.argmax(gaps * inside))
        raise MeasuredDataError(
            f"{_src(log_)}: the log has no samples for {gaps[k]:.4g} s (about "
            f"{gaps[k] / period - 1:.0f} samples at {log_.rate_hz:.4g} Hz) between log times "
            f"{_time(origin + log_.t[k])} and {_time(origin + log_.t[k + 1])} s, inside the "
            "trial; interpolating would invent the motion there. Record the trial again, or "
            "fix the logger's drops.")


class _Uniform:
    """The log on a uniform grid at its median rate, filtered; read at any times by splines."""

    def __init__(self, log_: MeasuredLog, cfg: MeasurementCfg, dT: float,
                 rate: float | None = None, phase: float = 0.0) -> None:
        """rate [Hz]: the grid's rate (default: the log's median); phase [s]: the grid's
        first time after the log's first sample (a cut log keeps the whole log's grid)."""
        rate = log_.rate_hz if rate is None else rate
        self.h = 1.0 / rate
        K = int(np.floor((log_.t[-1] - log_.t[0] - phase) / self.h + 1e-9))
        M = len(log_.t)
        if K > MAX_SPAN_FACTOR * M:  # long pauses: the uniform grid would dwarf the log
            raise MeasuredDataError(
                f"{_src(log_)}: the log spans {log_.t[-1] - log_.t[0]:.6g} s, "
                f"{K / M:.3g} times as long as its {M} samples at their median spacing "
                f"({self.h * 1e3:.4g} ms) take: it has long pauses. Cut the log to the "
                "trial (from just before the command starts to just after it ends).")
        self.t = log_.t[0] + phase + np.arange(K + 1) * self.h
        cutoffs = []
        self.antialias_hz = None
        if 1.0 / dT < 0.99 * rate:
            self.antialias_hz = ANTIALIAS_FRACTION / dT
            cutoffs.append((self.antialias_hz, ANTIALIAS_ORDER))
        if cfg.lowpass_hz is not None:
            if cfg.lowpass_hz >= 0.5 * rate:
                raise MeasuredDataError(
                    f"{_src(log_)}: measurement.lowpass_hz = {cfg.lowpass_hz} Hz is not below "
                    f"the log's Nyquist frequency {0.5 * rate:.4g} Hz; choose a lower cut-off")
            cutoffs.append((cfg.lowpass_hz, cfg.lowpass_order))
        self.filters = [Butterworth(order, fc, rate) for fc, order in cutoffs]
        self.min_samples = max([3 * (2 * f.sections + 1) + 1 for f in self.filters] + [4])
        if len(self.t) < self.min_samples:
            raise MeasuredDataError(f"{_src(log_)}: only {len(log_.t)} samples; the log needs "
                                    f"at least {self.min_samples} to be resampled")
        qg = self._filtered(log_.t, log_.q)
        self.q = CubicSpline(self.t, qg)
        self.v, self.velocity = self._velocity(log_, cfg, qg)
        self.u = None if log_.u is None else CubicSpline(self.t, self._filtered(log_.t, log_.u))
        self.qg = qg

    def _filtered(self, t: np.ndarray, x: np.ndarray) -> np.ndarray:
        xg = CubicSpline(t, x)(self.t)
        for f in self.filters:
            xg = f.filtfilt(xg)
        return xg

    def _velocity(self, log_: MeasuredLog, cfg: MeasurementCfg, qg: np.ndarray
                  ) -> tuple[CubicSpline, str]:
        if cfg.velocity == "measured" and log_.v is None:
            raise MeasuredDataError(f"{_src(log_)}: measurement.velocity is 'measured' but the "
                                    "log has no velocities; set it to 'estimate' or 'auto'")
        if log_.v is not None and cfg.velocity != "estimate":
            return CubicSpline(self.t, self._filtered(log_.t, log_.v)), "measured"
        d = cfg.differentiator
        n = max(int(round(d.window / self.h)) // 2 * 2 + 1, d.order + 1 + d.order % 2)
        if n > len(qg):
            raise MeasuredDataError(f"{_src(log_)}: the differentiator window ({n} samples) is "
                                    f"longer than the log ({len(qg)} samples); shorten "
                                    "measurement.differentiator.window")
        vg = savgol_derivative(qg, n, d.order, self.h)
        return CubicSpline(self.t, vg), (
            f"estimated (Savitzky-Golay, {n} samples = {n * self.h:.4g} s, order {d.order})")

    def best_start(self, ref: np.ndarray, dT: float, lo: float, hi: float) -> float:
        """The s in [lo, hi] minimising sum_k ||q(s + t_k) - ref_k||^2 (t_k = k dT): a
        least-squares match by FFT cross-correlation on a dT grid, refined to a fraction of
        a sample by a parabola through the three best costs."""
        N1 = len(ref)
        J = int(np.floor((hi - lo) / dT + 1e-9))
        x = self.q(lo + np.arange(J + N1) * dT) - ref[0]
        r = ref - ref[0]
        sq = np.concatenate([[0.0], np.cumsum(np.sum(x * x, axis=1))])
        cost = sq[N1:N1 + J + 1] - sq[:J + 1] + np.sum(r * r)
        cost -= 2.0 * correlate_valid(x, r).sum(axis=1)
        j = int(np.argmin(cost))
        frac = 0.0
        if 0 < j < J:
            c0, c1, c2 = cost[j - 1], cost[j], cost[j + 1]
            den = c0 - 2.0 * c1 + c2
            frac = 0.5 * (c0 - c2) / den if den > 0 else 0.0
        return float(lo + (j + frac) * dT)

