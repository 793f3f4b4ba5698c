"""BLAS threads: the learning loop runs every long trial with BLAS limited to one thread
(no idle worker spinning beside the trial) and gives the threads back afterwards."""

from __future__ import annotations

import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from conftest import paper_config
from ilc_pin.sim import blas
from ilc_pin.config.sections import parse_config
from ilc_pin.experiment import build_experiment
from ilc_pin.sim.rollout import TrialRunner


def blas_threads() -> list[int]:
    return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]


class Spy:
    """A trial runner that records the BLAS thread counts while each trial runs."""

    def __init__(self, runner: TrialRunner) -> None:
        self.runner, self.seen = runner, []
        self.t = runner.t
        self.v0 = runner.v0

    def run(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        self.seen.append(blas_threads())
        return self.runner.run(*args, **kwargs)


def loop_with(dt: float, iterations: int):  # type: ignore[no-untyped-def]
    data = paper_config("ex1b_law2b", time={"dt": dt, "T": 0.5},
                        stop={"tolerance": 1e-12, "max_iterations": iterations})
    exp = build_experiment(parse_config(data, None, "blas"))
    exp.loop.runner = Spy(exp.loop.runner)  # type: ignore[assignment]
    return exp.loop, data


@pytest.fixture
def two_blas_threads():  # type: ignore[no-untyped-def]
    with threadpool_limits(2, user_api="blas"):
        if not blas_threads() or max(blas_threads()) < 2:
            pytest.skip("BLAS runs one thread here (one CPU, or OPENBLAS_NUM_THREADS=1): "
                        "there is nothing to limit")
        yield blas_threads()


def test_long_trials_run_with_one_blas_thread_and_updates_get_them_back(
        two_blas_threads, tmp_path) -> None:  # type: ignore[no-untyped-def]
    loop, data = loop_with(dt=0.0005, iterations=2)  # N = 1000 samples
    assert len(loop.runner.t) - 1 >= blas.MIN_SAMPLES
    loop.run(tmp_path / "run", data)
    assert loop.runner.seen and all(set(s) == {1} for s in loop.runner.seen)
    assert blas_threads() == two_blas_threads


def test_short_trials_are_not_limited(two_blas_threads, tmp_path):  # type: ignore[no-untyped-def]
    loop, data = loop_with(dt=0.005, iterations=1)  # N = 100: products too small for threads
    loop.run(tmp_path / "run", data)
    assert all(s == two_blas_threads for s in loop.runner.seen)


def test_the_limit_is_restored_when_a_trial_fails(two_blas_threads):  # type: ignore[no-untyped-def]
    with pytest.raises(RuntimeError), blas.single_thread():
        assert set(blas_threads()) == {1}
        raise RuntimeError("trial crashed")
    assert blas_threads() == two_blas_threads
