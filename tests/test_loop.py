"""The learning loop: stop rules, results on disk, interruption and resume."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import paper_config
from ilc_pin.config.sections import parse_config
from ilc_pin.errors import ResultsError
from ilc_pin.experiment import build_experiment
from ilc_pin.loop import Progress
from ilc_pin.store.results import TRIAL_FIELDS, load_run


def run(data, out, resume=False, on_trial=None):
    cfg = parse_config(data)
    return build_experiment(cfg).loop.run(out, cfg.resolved(), resume=resume, on_trial=on_trial)


def test_the_summary_counts_updates_and_lists_J_per_trial(tmp_path) -> None:
    summary = run(paper_config("ex1b_law2b"), tmp_path)
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk == summary
    assert summary["stop_reason"] == "converged" and summary["converged"] is True
    assert summary["iterations"] == len(summary["J"]) - 1
    assert summary["J"][-1] < 1e-4 <= min(summary["J"][:-1])


def test_every_trial_is_written_and_reads_back_unchanged(tmp_path) -> None:
    data = paper_config("ex1b_law1a_law2b")
    seen = []
    run(data, tmp_path, on_trial=lambda p: seen.append(p.trial))
    loaded = load_run(tmp_path)
    assert len(loaded.trials) == len(seen) and loaded.config["name"] == "ex1b_law1a_law2b"
    for a, b in zip(seen, loaded.trials):
        for name in TRIAL_FIELDS:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert a.J == b.J and a.index == b.index
    t = loaded.trials[0]
    assert t.q.shape == (101, 2) and t.u_ff.shape == (100, 2) and t.e.shape == (101, 4)
    assert np.all(t.u_ff == 0.0)
    np.testing.assert_allclose(t.e, t.r - t.y)


def interrupt_after(n):
    def hook(p: Progress) -> None:
        if p.trial.index == n:
            raise KeyboardInterrupt
    return hook


def test_an_interrupted_run_keeps_its_trials_and_resumes_to_the_same_result(tmp_path) -> None:
    data = paper_config("ex1b_law2b")
    whole = run(data, tmp_path / "whole")
    with pytest.raises(KeyboardInterrupt):
        run(data, tmp_path / "cut", on_trial=interrupt_after(5))
    cut = load_run(tmp_path / "cut")
    assert cut.summary["stop_reason"] == "interrupted" and len(cut.trials) == 6
    resumed = run(data, tmp_path / "cut", resume=True)
    assert resumed == whole
    a, b = load_run(tmp_path / "whole"), load_run(tmp_path / "cut")
    np.testing.assert_array_equal(a.trials[-1].u_ff, b.trials[-1].u_ff)


def test_a_folder_with_trials_is_not_overwritten_without_resume(tmp_path) -> None:
    data = paper_config("ex1b_feedback_only")
    run(data, tmp_path)
    with pytest.raises(ResultsError, match="--resume"):
        run(data, tmp_path)


def test_resume_refuses_a_different_config(tmp_path) -> None:
    data = paper_config("ex1b_law2b")
    with pytest.raises(KeyboardInterrupt):
        run(data, tmp_path, on_trial=interrupt_after(1))
    data["stop"]["tolerance"] = 1e-5
    with pytest.raises(ResultsError, match="differs"):
        run(data, tmp_path, resume=True)


def test_a_diverging_run_stops_cleanly_and_keeps_its_finished_trials(tmp_path) -> None:
    summary = run(paper_config("ex1b_law2a"), tmp_path)
    assert summary["stop_reason"] == "diverged" and not summary["converged"]
    loaded = load_run(tmp_path)
    assert len(loaded.trials) == len(summary["J"]) >= 2
    assert all(np.isfinite(t.J) for t in loaded.trials[:-1])


def test_resuming_a_finished_run_changes_nothing(tmp_path) -> None:
    data = paper_config("ex1b_law2a")
    first = run(data, tmp_path)
    assert run(data, tmp_path, resume=True) == first


def test_patience_stops_after_that_many_trials_without_a_new_best(tmp_path) -> None:
    data = paper_config("ex1b_law2b")
    data["stop"] = {"tolerance": 1e-9, "max_iterations": 50, "patience": 2}
    summary = run(data, tmp_path)
    J = summary["J"]
    assert summary["stop_reason"] == "no_improvement"
    assert min(J[-2:]) >= min(J[:-2])
    assert all(min(J[i - 2:i]) < min(J[:i - 2]) for i in range(3, len(J) - 1))


def test_max_iterations_counts_learning_updates(tmp_path) -> None:
    data = paper_config("ex1b_law2c")
    data["stop"]["max_iterations"] = 3
    summary = run(data, tmp_path)
    assert summary["stop_reason"] == "max_iterations" and summary["iterations"] == 3
    assert len(load_run(tmp_path).trials) == 4


def test_a_phase_schedule_switches_updates_after_convergence(tmp_path) -> None:
    data = paper_config("ex1b_law2b")
    data["learning"]["phases"] = [{"name": "tracking"}, {"name": "hold", "iterations": 2,
                                                         "updates": []},
                                  {"name": "retrack"}]
    summary = run(data, tmp_path)
    phases = summary["phases"]
    first = phases.index("hold")
    assert phases[first:first + 2] == ["hold", "hold"] and phases[-1] == "retrack"
    J = summary["J"]
    assert J[first] == J[first - 1]  # no update in the hold phase: the same trial again
    assert summary["stop_reason"] == "converged"
