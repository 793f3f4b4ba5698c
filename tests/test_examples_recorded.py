"""The example recorded trials (examples/recorded/): every format holds the same trial, and
the script that makes them from the project's own simulation makes exactly these."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest

from ilc_pin import load_config
from ilc_pin.io.alignment import align
from ilc_pin.experiment import build_experiment
from ilc_pin.model.build import build_robot
from ilc_pin.io.measured import read_measured
from measured_helpers import ROOT

EXAMPLES = ROOT / "examples" / "recorded"
FILES = ["trial.npz", "trial.bag", "trial_sqlite3", "trial_sqlite3/trial_sqlite3.db3",
         "trial_mcap", "trial_mcap/trial_mcap.mcap"]
CONFIG = ROOT / "configs" / "robot" / "ur5_position_circle.yaml"


def names() -> tuple[str, ...]:
    return tuple(build_robot(load_config(CONFIG).robot).joint_names)


@pytest.fixture(scope="module")
def csv_log():
    return read_measured(EXAMPLES / "trial.csv", names())


@pytest.mark.parametrize("name", FILES)
def test_every_example_format_holds_the_same_trial_as_the_csv(csv_log, name):
    log = read_measured(EXAMPLES / name, csv_log.joint_names)
    assert np.abs(log.t - csv_log.t).max() < 5e-7  # ns stamps vs a double at 1.77e9 s
    assert np.abs(log.q - csv_log.q).max() < 1e-9
    assert log.command_t0 == pytest.approx(csv_log.command_t0, abs=5e-7)


def test_the_examples_are_a_500hz_log_with_a_lead_in(csv_log):
    assert csv_log.rate_hz == pytest.approx(500.0, rel=1e-2)
    assert csv_log.command_t0 - csv_log.t[0] == pytest.approx(0.3, abs=1e-3)
    assert csv_log.v is None and csv_log.u is None


@pytest.mark.slow
def test_the_script_makes_these_examples_and_their_delay_is_recovered(tmp_path, csv_log):
    spec = importlib.util.spec_from_file_location(
        "make_recorded_trials", ROOT / "examples" / "make_recorded_trials.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    script.make(CONFIG, tmp_path)
    again = read_measured(tmp_path / "trial.csv", csv_log.joint_names)
    assert np.array_equal(again.t, csv_log.t) and np.array_equal(again.q, csv_log.q)
    for name in FILES:  # bags too: the same samples
        assert np.abs(read_measured(tmp_path / name, csv_log.joint_names).q - csv_log.q).max() \
            < 1e-9
    cfg = load_config(CONFIG)
    cfg = cfg.replace(update={"initial_state": cfg.initial_state.replace(
        update={"velocity": "at_rest"})})  # as the script starts it
    ex = build_experiment(cfg)
    trial = ex.runner.run(0, np.zeros((cfg.time.N, ex.robot.nv)))
    t = trial.t
    *_, a = align(csv_log, t, trial.r[:, :6], cfg.measurement, q_pred=trial.q)
    assert a.method == "command_stamps" and abs(a.delay - 0.002) < 0.5 * cfg.time.dt
    json.dumps(a.to_dict())
