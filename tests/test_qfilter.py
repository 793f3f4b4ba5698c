"""The Q-filter is a zero-phase low-pass with gain 1/2 at its cut-off, and the loop applies
it to the summed update of any learning law."""

from __future__ import annotations

import numpy as np
import pytest

from noilc_helpers import NOILC, PAPER, config, config_data
from ilc_pin.errors import ConfigError
from ilc_pin.experiment import build_experiment
from ilc_pin.learning.qfilter import QFilter
from ilc_pin.store.results import load_run

DT = 0.005
t = np.arange(200) * DT
MIDDLE = slice(50, 150)  # away from the ends, where the padding acts


def test_a_constant_passes_unchanged() -> None:
    u = np.tile([3.0, -2.0], (200, 1))
    np.testing.assert_allclose(QFilter(20.0, 2, DT)(u), u, rtol=0, atol=1e-12)


@pytest.mark.parametrize("frequency", [1.0, 5.0, 20.0, 60.0])
def test_a_sinusoid_is_scaled_by_the_squared_butterworth_gain_without_phase_shift(
        frequency: float) -> None:
    cutoff, order = 20.0, 2
    s = np.sin(2 * np.pi * frequency * t)
    warp = np.tan(np.pi * frequency * DT) / np.tan(np.pi * cutoff * DT)  # bilinear transform
    gain = 1.0 / (1.0 + warp ** (2 * order))  # |H|^2: once forward, once backward
    y = QFilter(cutoff, order, DT)(s)
    np.testing.assert_allclose(y[MIDDLE], gain * s[MIDDLE], rtol=0, atol=1e-4)


def test_the_gain_at_the_cut_off_is_one_half() -> None:
    s = np.sin(2 * np.pi * 20.0 * t)
    y = QFilter(20.0, 3, DT)(s)
    np.testing.assert_allclose(y[MIDDLE], 0.5 * s[MIDDLE], rtol=0, atol=1e-6)


def test_filtering_acts_along_time_only() -> None:
    u = np.random.default_rng(0).normal(size=(200, 3))
    f = QFilter(10.0, 2, DT)
    np.testing.assert_allclose(f(u)[:, 1], f(u[:, 1]), rtol=0, atol=1e-14)


@pytest.mark.parametrize("cutoff", [100.0, 150.0])
def test_a_cut_off_at_or_above_nyquist_is_a_config_error(cutoff: float) -> None:
    data = config_data(PAPER / "ex1b_law2b.yaml")
    data["learning"]["q_filter"] = {"cutoff_hz": cutoff}
    with pytest.raises(ConfigError, match=r"'learning.q_filter.cutoff_hz': cut-off .* must "
                                          r"lie in \(0, 100\) Hz"):
        build_experiment(config(data))


def test_an_unknown_q_filter_key_is_a_config_error() -> None:
    data = config_data(PAPER / "ex1b_law2b.yaml")
    data["learning"]["q_filter"] = {"cutoff": 20.0}
    with pytest.raises(ConfigError, match="unknown key 'cutoff' in 'learning.q_filter'"):
        config(data)


@pytest.mark.parametrize("path", [PAPER / "ex1b_law2b.yaml", PAPER / "ex1b_law1a_law2b.yaml",
                                  NOILC / "ex1b_noilc.yaml"])
def test_the_loop_filters_the_updated_feedforward_of_any_law(path, tmp_path) -> None:
    data = config_data(path)
    data["learning"]["q_filter"] = {"cutoff_hz": 15.0, "order": 2}
    data["stop"] = {"max_iterations": 2, "tolerance": 1e-12}
    cfg = config(data, path.parent)
    exp = build_experiment(cfg)
    exp.loop.run(tmp_path, cfg.resolved())
    trials = load_run(tmp_path).trials
    unfiltered = trials[0].u_ff + sum(u.delta(trials[0]) for u in exp.loop.phases[0].updates)
    np.testing.assert_allclose(trials[1].u_ff, QFilter(15.0, 2, DT)(unfiltered),
                               rtol=0, atol=1e-9)
    assert np.abs(trials[1].u_ff - unfiltered).max() > 1e-6  # the filter did something
