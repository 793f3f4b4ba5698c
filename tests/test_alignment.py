"""Time alignment of measured logs (ilc_pin/alignment.py): the log of a simulated trial, as a
robot records it (another rate, jittered stamps, lead-in, delay, noise), is put back on the
trial's grid; start, delay, positions and velocities are recovered."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from scipy.interpolate import CubicHermiteSpline

from ilc_pin.io.alignment import align
from ilc_pin.config.sections import DifferentiatorCfg, MeasurementCfg
from ilc_pin.errors import MeasuredDataError
from ilc_pin.io.measured import MeasuredLog
from ilc_pin.io.recording import record
from measured_helpers import NAMES, planar_trial

DT = 0.001
DELAY = 2 * DT
NOISE = 1e-4


@pytest.fixture(scope="module")
def trial():
    return planar_trial()


def motion(trial, t):
    """The trial's true q and v at trial times t (held before 0 and after T)."""
    spline = CubicHermiteSpline(trial.t, trial.q, trial.v, axis=0)
    inside = (t > 0) & (t < trial.t[-1])
    tc = np.clip(t, 0.0, trial.t[-1])
    return spline(tc), np.where(inside[:, None], spline(tc, 1), 0.0)


def robot_log(trial, **kw):
    """A 500 Hz log with 0.1 ms jitter, 0.3 s lead-in, a 2-sample delay, 1e-4 rad noise."""
    args = dict(rate_hz=500.0, jitter=1e-4, lead_in=0.3, delay_samples=2, noise_std=NOISE,
                seed=3)
    return record(trial, NAMES, **(args | kw))


def without_stamps(log):
    return dataclasses.replace(log, command_t0=None)


def test_a_500hz_log_of_a_1khz_trial_is_aligned_from_the_command_stamps(trial):
    log = robot_log(trial)
    q, v, u, a = align(log, trial.t, trial.r[:, :2], MeasurementCfg(), q_pred=trial.q)
    assert a.method == "command_stamps" and a.start == pytest.approx(0.3, abs=1e-12)
    assert abs(a.delay - DELAY) < 0.5 * DT  # the delay within half a sample
    assert a.delay_identified and not a.delay_compensated
    assert a.log_rate_hz == pytest.approx(500.0, rel=1e-2)
    q_true, v_true = motion(trial, trial.t - DELAY)  # the learner sees the delayed motion
    assert np.abs(q - q_true).max() < 5 * NOISE
    assert np.sqrt(np.mean((v - v_true) ** 2)) < 0.02
    assert u is None and q.shape == v.shape == (len(trial.t), 2)


def test_the_delay_is_recovered_against_the_reference_when_no_prediction_is_given(trial):
    tracked = dataclasses.replace(trial, r=np.hstack([trial.q, trial.v]))  # perfect tracking
    log = robot_log(trial, delay_samples=3, seed=4)
    *_, a = align(log, trial.t, tracked.r[:, :2], MeasurementCfg())
    assert abs(a.delay - 3 * DT) < 0.5 * DT


def test_compensating_the_delay_gives_the_motion_at_the_commands_time(trial):
    log = robot_log(trial)
    q, _, _, a = align(log, trial.t, trial.r[:, :2], MeasurementCfg(compensate_delay=True),
                       q_pred=trial.q)
    assert a.delay_compensated
    assert np.abs(q - trial.q).max() < 5 * NOISE


def test_a_given_start_time_trims_the_lead_in(trial):
    log = without_stamps(robot_log(trial))
    q, _, _, a = align(log, trial.t, trial.r[:, :2], MeasurementCfg(start=0.3), q_pred=trial.q)
    assert a.method == "start_time" and a.start == 0.3
    assert abs(a.delay - DELAY) < 0.5 * DT
    assert np.abs(q - motion(trial, trial.t - DELAY)[0]).max() < 5 * NOISE


def test_without_stamps_the_start_is_found_by_cross_correlation(trial):
    for delay_samples in (0, 2):
        log = without_stamps(robot_log(trial, delay_samples=delay_samples))
        q, _, _, a = align(log, trial.t, trial.r[:, :2], MeasurementCfg(), q_pred=trial.q)
        assert a.method == "cross_correlation" and not a.delay_identified
        assert abs(a.start - (0.3 + delay_samples * DT)) < 0.5 * DT  # lead-in + delay
        assert np.abs(q - trial.q).max() < 5 * NOISE


def test_a_known_latency_is_taken_out_and_the_remaining_delay_is_estimated(trial):
    """A logger 4 samples late, latency 3 ms given: read at start + 3 ms; the delay found
    is the 1 ms beyond it; the motion is the arm's 1 ms late, nothing marked."""
    log = robot_log(trial, delay_samples=4, seed=5)
    q, _, _, a = align(log, trial.t, trial.r[:, :2], MeasurementCfg(latency=0.003),
                       q_pred=trial.q)
    assert a.method == "command_stamps" and a.latency == 0.003 and a.start == pytest.approx(0.3)
    assert abs(a.delay - DT) < 0.5 * DT and not a.start_from_motion
    assert np.abs(q - motion(trial, trial.t - DT)[0]).max() < 5 * NOISE
    exact = MeasurementCfg(start=0.3, latency=0.004)
    q, _, _, a = align(without_stamps(log), trial.t, trial.r[:, :2], exact, q_pred=trial.q)
    assert a.method == "start_time" and abs(a.delay) < 0.5 * DT and not a.start_from_motion
    assert np.abs(q - trial.q).max() < 5 * NOISE


def test_a_start_or_a_delay_found_from_the_motion_is_marked(trial):
    """Cross-correlation (the latency is then in the start found, not added again) and a
    compensated estimated delay are marked; stamps alone or a given latency are not."""
    log = robot_log(trial, delay_samples=4, seed=6)
    marked = {
        "stamps": (log, MeasurementCfg(), False),
        "stamps + latency": (log, MeasurementCfg(latency=0.004), False),
        "compensated": (log, MeasurementCfg(compensate_delay=True), True),
        "no stamps": (without_stamps(log), MeasurementCfg(), True),
        "no stamps + latency": (without_stamps(log), MeasurementCfg(latency=0.004), True),
    }
    for name, (lg, cfg, want) in marked.items():
        q, _, _, a = align(lg, trial.t, trial.r[:, :2], cfg, q_pred=trial.q)
        assert a.start_from_motion is want, name
        assert a.to_dict()["start_from_motion"] is want
    assert a.latency == 0.0 and abs(a.start - 0.304) < 0.5 * DT  # latency inside the start
    assert np.abs(q - trial.q).max() < 5 * NOISE


def test_first_sample_starts_the_trial_at_the_first_log_sample(trial):
    log = robot_log(trial, lead_in=0.0, delay_samples=0)
    q, _, _, a = align(log, trial.t, trial.r[:, :2], MeasurementCfg(start="first_sample"))
    assert a.method == "first_sample" and a.start == log.t[0]
    assert np.abs(q - motion(trial, trial.t + log.t[0])[0]).max() < 5 * NOISE


def test_a_1khz_log_is_decimated_to_a_250hz_grid_without_aliasing(trial):
    """A 200 Hz vibration is above the 125 Hz Nyquist frequency of a 250 Hz grid: read
    sample by sample it would alias to 50 Hz; the anti-aliasing low-pass removes it."""
    log = robot_log(trial, rate_hz=1000.0, delay_samples=0)
    vibration = 1e-3 * np.sin(2 * np.pi * 200.0 * log.t)[:, None]
    log = dataclasses.replace(log, q=log.q + vibration)
    grid = trial.t[::4]
    q, v, _, a = align(log, grid, trial.r[::4, :2], MeasurementCfg(), q_pred=trial.q[::4])
    assert a.antialias_hz == pytest.approx(100.0)
    assert np.abs(q - trial.q[::4]).max() < 3 * NOISE
    naive = np.column_stack([np.interp(0.3 + grid, log.t, log.q[:, j]) for j in range(2)])
    assert np.abs(naive - trial.q[::4]).max() > 5e-4  # what aliasing would have left


def test_on_a_coarse_grid_a_delay_shorter_than_one_of_its_samples_is_recovered(trial):
    log = robot_log(trial, rate_hz=1000.0, delay_samples=3)  # 3 ms on a 4 ms grid
    *_, a = align(log, trial.t[::4], trial.r[::4, :2], MeasurementCfg(), q_pred=trial.q[::4])
    assert abs(a.delay - 3 * DT) < 0.5 * DT


def test_velocity_is_estimated_from_positions_when_the_log_has_none(trial):
    log = robot_log(trial, delay_samples=0)
    _, v, _, a = align(log, trial.t, trial.r[:, :2], MeasurementCfg())
    assert a.velocity.startswith("estimated (Savitzky-Golay")
    inner = slice(20, -20)  # the kinks where the robot starts and stops
    assert np.sqrt(np.mean((v[inner] - trial.v[inner]) ** 2)) < 0.01


def test_logged_velocities_are_used_unless_estimation_is_asked_for(trial):
    log = robot_log(trial, delay_samples=0, velocity=True, effort=True)
    _, v, u, a = align(log, trial.t, trial.r[:, :2], MeasurementCfg())
    assert a.velocity == "measured"  # the log's own, noise (1e-4 rad / dT) included
    assert 0.5 < np.sqrt(np.mean((v - trial.v) ** 2)) / (NOISE / DT) < 1.5
    assert u is not None and u.shape == (len(trial.t) - 1, 2)
    _, v, _, b = align(log, trial.t, trial.r[:, :2], MeasurementCfg(velocity="estimate"))
    assert b.velocity.startswith("estimated")
    assert np.sqrt(np.mean((v[20:-20] - trial.v[20:-20]) ** 2)) < 0.01


def test_a_wider_differentiator_window_gives_less_velocity_noise(trial):
    log = robot_log(trial, delay_samples=0, noise_std=1e-3)
    errs = []
    for window in (0.01, 0.04):
        cfg = MeasurementCfg(differentiator=DifferentiatorCfg(window=window))
        _, v, _, _ = align(log, trial.t, trial.r[:, :2], cfg)
        errs.append(np.sqrt(np.mean((v[50:-50] - trial.v[50:-50]) ** 2)))
    assert errs[1] < 0.5 * errs[0]


def test_the_optional_zero_phase_low_pass_removes_noise_without_lag(trial):
    log = robot_log(trial, delay_samples=0, noise_std=1e-3)
    plain = align(log, trial.t, trial.r[:, :2], MeasurementCfg())
    low = align(log, trial.t, trial.r[:, :2], MeasurementCfg(lowpass_hz=20.0), q_pred=trial.q)
    err = [np.sqrt(np.mean((x[0] - trial.q) ** 2)) for x in (plain, low)]
    assert err[1] < 0.3 * err[0]
    assert low[3].lowpass_hz == 20.0
    assert abs(low[3].delay) < 0.5 * DT  # zero phase: no lag added


def test_a_log_shorter_than_the_trial_says_how_much_is_missing(trial):
    log = robot_log(trial, tail=0.0)
    keep = log.t < 0.3 + 0.8
    short = MeasuredLog(log.t[keep], log.q[keep], None, None, NAMES, "short.csv", 0.3)
    with pytest.raises(MeasuredDataError, match=r"short\.csv: the log is shorter than the trial"
                       r".*0\.2\d* s after its last sample missing"):
        align(short, trial.t, trial.r[:, :2], MeasurementCfg())


def test_a_gap_in_the_log_inside_the_trial_is_an_error_but_outside_it_is_not(trial):
    log = robot_log(trial)
    for where, fails in ((0.8, True), (0.1, False)):  # log time: in the motion, in the lead-in
        keep = (log.t < where) | (log.t > where + 0.04)
        gappy = dataclasses.replace(log, t=log.t[keep], q=log.q[keep])
        if fails:
            with pytest.raises(MeasuredDataError, match=r"no samples for 0\.04\d* s .* inside "
                               "the trial"):
                align(gappy, trial.t, trial.r[:, :2], MeasurementCfg())
        else:
            align(gappy, trial.t, trial.r[:, :2], MeasurementCfg())


def test_command_stamps_asked_for_but_absent_is_an_error_that_says_what_to_do(trial):
    log = without_stamps(robot_log(trial))
    with pytest.raises(MeasuredDataError, match="command_t0"):
        align(log, trial.t, trial.r[:, :2], MeasurementCfg(start="command_stamps"))


def test_a_low_pass_above_the_logs_nyquist_frequency_is_an_error(trial):
    with pytest.raises(MeasuredDataError, match="Nyquist"):
        align(robot_log(trial), trial.t, trial.r[:, :2], MeasurementCfg(lowpass_hz=300.0))


def test_a_reference_or_prediction_of_the_wrong_shape_is_an_error(trial):
    log = robot_log(trial)
    with pytest.raises(MeasuredDataError, match=r"q_pred has shape \(10, 2\)"):
        align(log, trial.t, trial.r[:, :2], MeasurementCfg(), q_pred=trial.q[:10])
    with pytest.raises(MeasuredDataError, match="q_ref has shape"):
        align(log, trial.t, trial.r, MeasurementCfg())


def test_the_alignment_is_stored_as_plain_json(trial):
    *_, a = align(robot_log(trial), trial.t, trial.r[:, :2], MeasurementCfg())
    data = json.loads(json.dumps(a.to_dict()))
    assert data["method"] == "command_stamps" and data["start"] == pytest.approx(0.3)
    assert set(data) >= {"start", "delay", "method", "log_rate_hz", "velocity"}


@pytest.mark.parametrize("rate_hz, refused", [(5.0, True), (90.0, True), (100.0, False),
                                              (500.0, False)])
def test_a_log_more_than_ten_grid_steps_between_samples_is_refused(trial, rate_hz, refused):
    """The rate rule: the median sample spacing may be at most MAX_SPACING_STEPS (10) steps
    of the trial's grid (1 ms here: a 100 Hz log is the slowest accepted)."""
    from ilc_pin.io.alignment import MAX_SPACING_STEPS

    assert MAX_SPACING_STEPS == 10
    log = robot_log(trial, rate_hz=rate_hz, jitter=0.0)
    cfg = MeasurementCfg()
    if refused:
        with pytest.raises(MeasuredDataError, match=rf"{rate_hz:g} samples per second .* too "
                                                    "slow for the trial's grid of 1000 Hz"):
            align(log, trial.t, trial.r[:, :2], cfg, q_pred=trial.q)
    else:
        q, *_ = align(log, trial.t, trial.r[:, :2], cfg, q_pred=trial.q)
        assert np.isfinite(q).all()


def test_values_that_overflow_the_resampling_are_a_measured_data_error(trial):
    """Values within the reader's bound can still overflow a spline through huge jumps
    between samples; the spline's failure becomes the one-paragraph error."""
    log = robot_log(trial)
    q = log.q.copy()
    q[::2] = 1e300  # bypasses read_measured's bound: a MeasuredLog made in Python
    bad = dataclasses.replace(log, q=q)
    with pytest.raises(MeasuredDataError, match="resampl"):
        align(bad, trial.t, trial.r[:, :2], MeasurementCfg(), q_pred=trial.q)


@pytest.mark.parametrize("velocity", ["measured", "estimate"])
def test_a_long_log_with_a_known_start_is_cut_to_the_trial_without_changing_it(
        trial, monkeypatch, velocity):
    """A 20 s lead-in and a 20 s tail around a 1 s trial: the log cut to the window (plus
    CROP_MARGIN_S) gives the trial the whole log gives, to 1e-9 rad."""
    from ilc_pin.io import alignment

    log = robot_log(trial, lead_in=20.0, tail=20.0, velocity=True)
    cfg = MeasurementCfg(velocity=velocity)
    cut = align(log, trial.t, trial.r[:, :2], cfg, q_pred=trial.q)
    monkeypatch.setattr(alignment, "_cropped", lambda log_, *_: log_)
    whole = align(log, trial.t, trial.r[:, :2], cfg, q_pred=trial.q)
    assert np.abs(cut[0] - whole[0]).max() < 1e-9
    assert np.abs(cut[1] - whole[1]).max() < 1e-9
    assert cut[3].start == whole[3].start and abs(cut[3].delay - whole[3].delay) < 1e-12


# ---- fuzz: any log and settings give a trial on the grid or a MeasuredDataError ------------

from hypothesis import event, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=150, deadline=None)
@given(rate=st.sampled_from([20.0, 100.0, 250.0, 500.0, 1000.0, 4000.0]),
       duration=st.floats(0.05, 3.0), offset=st.floats(-1.5, 0.3),
       start=st.one_of(st.sampled_from(["auto", "command_stamps", "first_sample"]),
                       st.floats(-0.5, 1.0)),
       lowpass=st.one_of(st.none(), st.floats(0.5, 300.0)),
       velocity=st.sampled_from(["auto", "measured", "estimate"]),
       window=st.floats(0.001, 0.2), grid_step=st.sampled_from([1, 4, 10]),
       has_v=st.booleans(), stamps=st.booleans(), seed=st.integers(0, 3),
       latency=st.one_of(st.none(), st.floats(0.0, 0.5)))
def test_any_log_is_aligned_or_refused_with_a_measured_data_error(
        rate, duration, offset, start, lowpass, velocity, window, grid_step, has_v, stamps, seed,
        latency):
    trial = planar_trial()
    rng = np.random.default_rng(seed)
    n = max(2, int(duration * rate))
    t = offset + np.arange(n) / rate + rng.uniform(0, 0.3 / rate, n)
    q = trial.q[0] + 0.1 * rng.standard_normal((n, 2)).cumsum(axis=0) / np.sqrt(n)
    log = MeasuredLog(t, q, q * 0.5 if has_v else None, None, NAMES, "fuzz",
                      0.2 if stamps else None)
    cfg = MeasurementCfg(start=start, lowpass_hz=lowpass, velocity=velocity,
                         differentiator=DifferentiatorCfg(window=window), latency=latency)
    grid = trial.t[::grid_step]
    try:
        qa, va, _, a = align(log, grid, trial.r[::grid_step, :2], cfg)
    except MeasuredDataError as exc:
        assert "\n" not in str(exc)
        event(str(exc).split(":")[1][:30])
        return
    event("aligned")
    assert qa.shape == va.shape == (len(grid), 2)
    assert np.isfinite(qa).all() and np.isfinite(va).all() and np.isfinite(a.start)
