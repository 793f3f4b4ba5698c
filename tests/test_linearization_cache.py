"""The frozen linearization of `linearize: prediction` in a session folder: written by the
first committed step, read (not recomputed) by the next process, recomputed when the
config changes or the file is damaged, never a traceback."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import yaml

from ilc_pin.config.sections import parse_config
from ilc_pin.experiment import MODEL_UPDATES, build_experiment
from ilc_pin.learning.linearization import Linearizer
from ilc_pin.learning.norm_optimal import NormOptimal, predicted_trial
from ilc_pin.store.linearization_cache import LinearizationCache
from ilc_pin.io.logwriters import write_csv
from ilc_pin.session.session import Session
from robot_loop import Robot

CONFIG = Path(__file__).resolve().parent.parent / "configs" / "robot" / "ur5_position_circle.yaml"


def config(**update_changes):
    data = yaml.safe_load(CONFIG.read_text())
    data["learning"]["updates"][0] |= {"linearize": "prediction"} | update_changes
    return parse_config(data, CONFIG.parent, CONFIG.name)


def update_of(session_or_experiment) -> NormOptimal:
    ex = getattr(session_or_experiment, "experiment", session_or_experiment)
    update = ex.loop.phases[0].updates[0]
    assert isinstance(update, NormOptimal) and update.gains is not None
    return update


def cache_files(directory: Path) -> list[Path]:
    return sorted((directory / "cache").glob("norm_optimal_*.npz"))


def test_the_first_step_writes_the_frozen_linearization_and_the_next_reads_it(tmp_path):
    first = Session(config(), tmp_path / "s")
    assert first.step().command is not None
    (path,) = cache_files(tmp_path / "s")
    with np.load(path) as z:  # mark the stored gains: a reader that uses them shows it
        arrays = {k: z[k] for k in z.files}
    np.savez(path, **(arrays | {"K": 2.0 * arrays["K"]}))
    again = Session(config(), tmp_path / "s")
    np.testing.assert_array_equal(update_of(again).gains.K, 2.0 * update_of(first).gains.K)
    np.testing.assert_array_equal(update_of(again).frozen.A, update_of(first).frozen.A)
    assert again.cache.pending == {}  # nothing to write again


def test_the_stored_linearization_is_the_one_computed_along_the_prediction(tmp_path):
    Session(config(), tmp_path / "s").step()
    ex = build_experiment(config(), LinearizationCache(tmp_path / "s"))
    update = update_of(ex)  # the default: the model's trial after MODEL_UPDATES updates
    exact = NormOptimal(ex.learner, update.Q, update.R, update.S)
    predicted = predicted_trial(ex.learner, ex.runner, ex.loop.initial_u_ff(),
                                ex.config.stop.state_limit, exact, MODEL_UPDATES)
    assert predicted.index == MODEL_UPDATES
    lin = Linearizer(ex.learner)(predicted)
    for name in ("A", "B", "C"):
        np.testing.assert_array_equal(getattr(update_of(ex).frozen, name), getattr(lin, name))


def test_a_changed_config_never_reads_the_stored_linearization(tmp_path):
    Session(config(), tmp_path / "s").step()
    (path,) = cache_files(tmp_path / "s")
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    np.savez(path, **(arrays | {"K": 2.0 * arrays["K"]}))
    cache = LinearizationCache(tmp_path / "s")
    changed = build_experiment(config(R=2.0e-3), cache)
    fresh = build_experiment(config(R=2.0e-3))
    np.testing.assert_array_equal(update_of(changed).gains.K, update_of(fresh).gains.K)
    assert [tmp_path / "s" / rel for rel in cache.pending] != [path]  # its own file


def test_a_damaged_file_is_recomputed_and_rewritten(tmp_path, caplog):
    first = Session(config(), tmp_path / "s")
    first.step()
    (path,) = cache_files(tmp_path / "s")
    good = path.read_bytes()
    for damage in (good[: len(good) // 2], b"not an npz file"):
        path.write_bytes(damage)
        with caplog.at_level(logging.WARNING, logger="ilc_pin.store.linearization_cache"):
            again = Session(config(), tmp_path / "s")
        assert "unusable" in caplog.text and "recomputing" in caplog.text
        caplog.clear()
        np.testing.assert_array_equal(update_of(again).gains.K, update_of(first).gains.K)
        assert len(again.cache.pending) == 1
    robot = Robot(yaml.safe_load(CONFIG.read_text()))  # the damaged file stays until the
    _, log = robot.play(tmp_path / "s" / "command.npz")  # next committed step rewrites it
    res = again.step(write_csv(tmp_path / "trial0.csv", log))
    assert res.trial is not None and not res.refused
    with np.load(path) as z:
        np.testing.assert_array_equal(z["K"], update_of(first).gains.K)
        np.testing.assert_array_equal(z["A"], update_of(first).frozen.A)
