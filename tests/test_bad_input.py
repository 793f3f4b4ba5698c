"""Files and values a user can hand over that used to give tracebacks: an initial_u_ff file
that is not a plain numeric array, a norm-optimal weight that makes the update fail."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import paper_config
from ilc_pin.cli import main
from ilc_pin.config.sections import load_config, parse_config
from ilc_pin.errors import ConfigError
from ilc_pin.experiment import build_experiment

N, NV = 100, 2  # ex1b_law2b: T = 0.5 s, dt = 0.005 s, planar 2-link arm


def u_ff_error(tmp_path: Path, name: str, write) -> str:
    path = tmp_path / name
    write(path)
    data = paper_config("ex1b_law2b")
    data["learning"]["initial_u_ff"] = str(path)
    with pytest.raises(ConfigError) as info:
        build_experiment(parse_config(data))
    return str(info.value)


@pytest.mark.parametrize("name, write", [
    ("u.npz", lambda p: np.savez(p, u=np.zeros((N, NV)))),
    ("u.npy", lambda p: p.write_bytes(pickle.dumps(np.zeros((N, NV))))),
    ("u.npy", lambda p: np.save(p, np.array([{"a": 1}] * 4, dtype=object))),
    ("u.txt", lambda p: np.savetxt(p, np.zeros((N, NV)))),
    ("passwd.npy", lambda p: p.write_text("root:x:0:0:root:/root:/bin/bash\n")),
    ("u.npy", lambda p: np.save(p, np.zeros((N, NV + 1)))),
    ("u.npy", lambda p: np.save(p, np.array(["a", "b"]))),
    ("u.npy", lambda p: p.write_bytes(b"\x93NUMPY\x01\x00")),
])
def test_an_initial_u_ff_that_is_not_a_plain_numeric_array_is_named(tmp_path, name, write) -> None:
    msg = u_ff_error(tmp_path, name, write)
    assert "'learning.initial_u_ff'" in msg and f"({N}, {NV})" in msg
    assert "allow_pickle" not in msg


def test_a_nan_in_initial_u_ff_is_called_non_finite(tmp_path) -> None:
    u = np.zeros((N, NV))
    u[3, 1] = np.nan
    msg = u_ff_error(tmp_path, "u.npy", lambda p: np.save(p, u))
    assert "1 non-finite values" in msg and "got (100, 2)" not in msg


def test_a_good_initial_u_ff_is_used(tmp_path) -> None:
    path = tmp_path / "u.npy"
    np.save(path, np.full((N, NV), 0.5))
    data = paper_config("ex1b_law2b")
    data["learning"]["initial_u_ff"] = str(path)
    loop = build_experiment(parse_config(data)).loop
    assert np.array_equal(loop.u_ff0, np.full((N, NV), 0.5))


def test_a_norm_optimal_weight_of_1e308_ends_the_run_as_an_outcome_keeping_trials(
        tmp_path, capsys) -> None:
    data = paper_config("ex1b_law2b", learning={"updates": [
        {"law": "norm_optimal", "Q": [1.0e308, 1.0, 1.0, 1.0], "R": 1.0}]})
    data["stop"] = {"max_iterations": 3}
    config = tmp_path / "c.yaml"
    config.write_text(yaml.safe_dump(data))
    out = tmp_path / "run"
    assert main(["run", str(config), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stop_reason"] in ("numerical_failure", "diverged")
    assert f"{summary['stop_reason']} after" in printed
    assert len(list((out / "trials").iterdir())) == summary["iterations"] + 1
    assert load_config(out / "config.yaml").learning.updates[0].law == "norm_optimal"


@pytest.mark.parametrize("setting, says", [
    ("time.dt=1e308", "dt = 1e+308 s is longer than 1 s"),  # was an OverflowError
    ("robot.damping={joint1: 1e308}", "'robot.damping.joint1'"),  # was a LinAlgError
    ("robot.damping={joint1: 1e6}", "RK4 sub-steps per sample"),  # within bounds, too stiff
])
def test_absurd_time_steps_and_damping_are_one_paragraph_config_errors(
        tmp_path, capsys, setting, says) -> None:
    from conftest import PAPER

    out = tmp_path / "run"
    assert main(["run", str(PAPER / "ex1b_law2b.yaml"), "--out", str(out),
                 "--set", setting]) == 2
    err = capsys.readouterr().err
    assert says in err and "Traceback" not in err and len(err.strip().splitlines()) <= 3
    assert not (out / "trials").exists()
