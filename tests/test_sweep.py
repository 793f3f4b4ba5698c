"""Sweeps: the file format (strict, errors naming the field), members made from a base
config, and runs on local processes and on real Dask clusters on 127.0.0.1 with the same
rows; a failing member does not stop the sweep; a killed coordinator loses nothing."""

from __future__ import annotations

import ast
import csv
import json
import os
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from conftest import PAPER, ROOT
from ilc_pin import ConfigError, load_run
from ilc_pin.sweep import Task, make_backend, parse_sweep, run_sweep
from ilc_pin.sweep.backends import InlineBackend, SweepError
from ilc_pin.sweep.runner import SweepProgress, run_tasks

BASE = str(PAPER / "ex1b_law2b.yaml")
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def sweep_data(**changes):
    data = {"name": "grid", "base": BASE, "set": {"stop.max_iterations": 3},
            "parameters": [{"path": "feedback.Kv", "values": [[50.0, 50.0], [40.0, 40.0]]},
                           {"name": "plant", "samples": 2, "seed": 3, "random": {
                               "conditions.seed": {"integers": [0, 1000]}}}]}
    return data | changes


def grid(tmp_path, **changes):
    return parse_sweep(sweep_data(**changes), tmp_path, "grid.yaml")


def rows(out: Path) -> list[dict[str, str]]:
    with (out / "sweep.csv").open() as f:
        return list(csv.DictReader(f))


def results(out: Path) -> list[dict[str, str]]:
    """sweep.csv without the columns that may differ between runs (time, worker)."""
    return [{k: v for k, v in r.items() if k != "wall_time"} for r in rows(out)]


# ---- the file ---------------------------------------------------------------------

def test_entries_are_crossed_first_slowest_and_zips_go_together(tmp_path) -> None:
    sweep = grid(tmp_path, parameters=[
        {"path": "feedback.Kp", "values": [1.0, 2.0]},
        {"zip": [{"path": "stop.max_iterations", "values": [3, 4, 5]},
                 {"path": "time.T", "range": {"start": 0.5, "stop": 1.5, "num": 3}}]}])
    members = list(sweep.members())
    assert sweep.size == len(members) == 6
    assert [(m.columns["feedback.Kp"], m.columns["stop.max_iterations"], m.columns["time.T"])
            for m in members] == [(1.0, 3, 0.5), (1.0, 4, 1.0), (1.0, 5, 1.5),
                                  (2.0, 3, 0.5), (2.0, 4, 1.0), (2.0, 5, 1.5)]
    cfg = sweep.member_config(members[4])
    assert cfg.feedback.Kp == 2.0 and cfg.stop.max_iterations == 4 and cfg.time.T == 1.0
    assert "feedback.Kp=2.0" in cfg.overrides and cfg.name == "grid-m0004"


@pytest.mark.parametrize("start, stop, num, scale", [
    (-3.0, 7.5, 12_345, "linear"), (1.0, 1.0 + 1e-300, 5, "linear"), (5.0, 5.0, 3, "linear"),
    (0.0, 1.0, 1, "linear"), (1e-300, 1e300, 10_001, "log"), (2.0, 1.0, 9_000, "log"),
    (0.1, 1000.0, 4096, "log"), (0.1, 1000.0, 4097, "log")])
def test_a_range_made_chunk_by_chunk_has_exactly_numpys_values(start, stop, num,
                                                               scale) -> None:
    import numpy as np

    from ilc_pin.sweep.spec import CHUNK, RangeCfg

    r = RangeCfg.validate({"start": start, "stop": stop, "num": num, "scale": scale})
    expected = (np.geomspace if scale == "log" else np.linspace)(start, stop, num)
    assert np.array_equal(np.array(list(r.values())), expected) and CHUNK == 4096


def test_a_log_range_goes_by_equal_ratios(tmp_path) -> None:
    sweep = grid(tmp_path, parameters=[{"path": "stop.tolerance", "range": {
        "start": 1e-6, "stop": 1e-3, "num": 4, "scale": "log"}}])
    values = [m.columns["stop.tolerance"] for m in sweep.members()]
    assert values == pytest.approx([1e-6, 1e-5, 1e-4, 1e-3], rel=1e-12)


def test_random_samples_are_seeded_and_more_samples_keep_the_first(tmp_path) -> None:
    def draws(samples, seed=3):
        sweep = grid(tmp_path, parameters=[{"name": "p", "samples": samples, "seed": seed,
                                            "random": {"stop.tolerance": {"uniform": [1, 2]},
                                                       "conditions.seed": {"integers": [0, 9]}}}])
        return [(m.columns["stop.tolerance"], m.columns["conditions.seed"])
                for m in sweep.members()]
    assert draws(3) == draws(3) and draws(5)[:3] == draws(3) and draws(3, 4) != draws(3)
    assert all(1 <= t < 2 and 0 <= s < 9 and isinstance(s, int) for t, s in draws(20))


def test_a_star_draws_a_value_for_every_entry_of_a_list(tmp_path) -> None:
    base = yaml.safe_load(Path(BASE).read_text())
    base["plant"] = {"robot": {"source": "planar_2link", "gravity": [0, 0, 0], "inertia": [
        {"link": "link1", "scale": 1.0}, {"link": "link2", "scale": 1.0}]}}
    sweep = parse_sweep({"config": base, "parameters": [{"name": "plant", "samples": 4, "random": {
        "plant.robot.inertia[*].scale": {"uniform": [0.8, 1.2]}}}]}, tmp_path, "mc.yaml")
    scales = [[i.scale for i in sweep.member_config(m).plant.robot.inertia]
              for m in sweep.members()]
    assert len(scales) == 4 and all(len(s) == 2 and 0.8 <= min(s) <= max(s) < 1.2
                                    for s in scales)
    assert len({x for s in scales for x in s}) == 8  # each link its own draw
    assert sweep.random_columns == ["plant", "plant.robot.inertia[0].scale",
                                    "plant.robot.inertia[1].scale"]


def test_derived_values_are_arithmetic_of_parameter_names(tmp_path) -> None:
    sweep = parse_sweep(yaml.safe_load((ROOT / "configs/sweeps/ex2a_gain_grid.yaml").read_text())
                        | {"base": str(PAPER / "ex2a_law2b.yaml")}, tmp_path, "g.yaml")
    pairs = [(u.Lv, u.Lp) for m in sweep.members()
             for u in [sweep.member_config(m).learning.updates[0]]]
    assert len(pairs) == 12 and (5.0, 50.0) in pairs and (40.0, 40.0) in pairs
    with pytest.raises(ConfigError, match="not an arithmetic expression"):
        grid(tmp_path, derived={"feedback.Kp": "__import__('os')"})
    with pytest.raises(ConfigError, match=r"unknown name\(s\) \['Kq'\]"):
        grid(tmp_path, parameters=[{"name": "Kv", "values": [1.0]}],
             derived={"feedback.Kp": "2 * Kq"})


@pytest.mark.parametrize("changes, expected", [
    ({"parameters": [{"path": "feedback.Kvv", "values": [1.0]}]},
     "'parameters[0].path': 'feedback.Kvv': unknown key 'Kvv' in 'feedback' (did you mean "
     "'Kv'?); the keys there are: type, Kp, Kv, Kd, Kn"),
    ({"parameters": [{"name": "p", "samples": 2,
                      "random": {"stop.tolerence": {"uniform": [1, 2]}}}]},
     "'parameters[0].random': 'stop.tolerence': unknown key 'tolerence' in 'stop'"),
    ({"set": {"learning.updates[2].L": 1}}, "'set': 'learning.updates[2].L': index [2] is "
                                            "out of range"),
    ({"parameters": [{"path": "feedback.Kp", "values": []}]},
     "'parameters[0].values' is empty: give at least one entry"),
    ({"parameters": []}, "'parameters' is empty"),
    ({"parameters": [{"path": "feedback.Kp", "range": {"start": 1, "stop": 2, "num": 0}}]},
     "'parameters[0].range.num': Input should be greater than 0"),
    ({"parameters": [{"path": "feedback.Kp", "values": [1.0], "valuez": [2]}]},
     "unknown key 'valuez' in 'parameters[0]'; allowed keys: name, path, values"),
    ({"paramters": []}, "unknown key 'paramters' in '(top level)'"),
    ({"parameters": [{"zip": [{"path": "feedback.Kp", "values": [1.0, 2.0]},
                              {"path": "feedback.Kv", "values": [1.0]}]}]},
     "zipped parameters must have equal lengths (feedback.Kp: 2, feedback.Kv: 1)"),
    ({"parameters": [{"path": "time.dt", "values": [0.005, "fast"]}]},
     "member 1 (time.dt=fast): invalid configuration:\n  - 'time.dt': Input should be a "
     "valid number"),
    ({"parameters": [{"name": "p", "samples": 2,
                      "random": {"stop.tolerance": {"uniform": [2, 1]}}}]},
     "uniform: expected [low, high] with low < high"),
])
def test_bad_sweeps_are_config_errors_naming_the_field(tmp_path, changes, expected) -> None:
    with pytest.raises(ConfigError) as info:
        sweep = grid(tmp_path, **changes)
        for m in sweep.members():
            sweep.member_config(m)
    assert expected in str(info.value)


# ---- derived expressions: bounded in size and in every value ------------------------

def derived_sweep(tmp_path, expr: str, a=(3.0, -4.5), b=(2, 7)):
    return grid(tmp_path, parameters=[{"name": "a", "values": list(a)},
                                      {"name": "b", "values": list(b)}],
                derived={"stop.tolerance": expr})


@pytest.mark.parametrize("expr, oracle", [
    ("a % b", lambda a, b: a % b), ("a // b", lambda a, b: a // b),
    ("b // 2 * 3 - -a", lambda a, b: b // 2 * 3 - -a), ("2 ** b / a", lambda a, b: 2 ** b / a),
    ("+a * (b - 1.5) ** 2", lambda a, b: +a * (b - 1.5) ** 2), ("b ** -1", lambda a, b: b ** -1)])
def test_every_operator_of_a_derived_value_computes_as_python_does(tmp_path, expr,
                                                                   oracle) -> None:
    sweep = derived_sweep(tmp_path, expr)
    for m in sweep.members():
        a, b = m.columns["a"], m.columns["b"]
        assert m.columns["stop.tolerance"] == oracle(a, b)
        assert dict(m.overrides)["stop.tolerance"] == oracle(a, b)


@pytest.mark.parametrize("expr, expected", [
    ("a @ b", "the operator @ is not supported"), ("~b", "the operator ~ is not supported"),
    ("a << b", "the operator << is not supported"), ("a if b else 1", "not an arithmetic"),
    ("a < b", "not an arithmetic"), ("f(a)", "not an arithmetic"), ("'x' * b", "is not a number"),
    ("True * a", "True is not a number"), ("a +", "not an arithmetic expression"),
    ("9 ** 9 ** 9", "9 ** 387420489 is about 10^3.7e+08, beyond 1e+300"),
    ("2 ** 10 ** 8", "2 ** 100000000 is about 10^3.01e+07, beyond 1e+300"),
    ("(a * 1e200) * 1e200", "a value is not finite (inf)"),
    ("10 ** 200 * 10 ** 200", "a value beyond +-1e+300 (about 10^400)"),
    ("(-a - 5) ** 0.5", "the result is a complex number"), ("a / (b - b)", "division by zero"),
    ("a % (b - b)", "division by zero"), ("0 ** -1", "zero to a negative power"),
    ("+".join(["a"] * 20_000), "39999 characters, more than 500"),
    ("-" * 10_000 + "a", "10001 characters, more than 500"),
    ("+".join(["a"] * 130), "518 syntax nodes, more than 500"),
    ("-" * 120 + "a", "nested more than 100 levels")])
def test_a_derived_expression_beyond_its_limits_is_refused_naming_it(tmp_path, expr,
                                                                     expected) -> None:
    with pytest.raises(ConfigError) as info:
        list(derived_sweep(tmp_path, expr).members())
    message = str(info.value)
    assert "'derived.stop.tolerance'" in message and repr(expr[:77])[:-1] in message
    assert "\n" not in message and len(message) < 600
    if expected:
        assert expected in message


def test_the_limits_of_a_derived_expression_are_inclusive(tmp_path) -> None:
    from ilc_pin.sweep.expression import MAX_DEPTH, MAX_LENGTH, MAX_NODES, parse_expression

    at_length = "a+" + " " * (MAX_LENGTH - 3) + "b"
    assert len(at_length) == MAX_LENGTH and derived_sweep(tmp_path, at_length).size == 4
    with pytest.raises(ConfigError, match=f"{MAX_LENGTH + 1} characters"):
        derived_sweep(tmp_path, at_length + " ")
    deep = "-" * (MAX_DEPTH - 2) + "+a"  # MAX_DEPTH levels: the signs and the name
    assert [m.columns["stop.tolerance"] for m in derived_sweep(
        tmp_path, deep, a=(3.0,)).members()] == [3.0, 3.0]
    with pytest.raises(ConfigError, match="nested more than"):
        derived_sweep(tmp_path, "-" + deep)
    parentheses = "(" * 60 + "a" + ")" * 60 + " * b"  # add no depth
    assert [m.columns["stop.tolerance"] for m in derived_sweep(
        tmp_path, parentheses, a=(3.0,)).members()] == [6.0, 21.0]
    sums = "+".join(["1"] * 50)  # 50 constants, 49 BinOps and their 49 Add nodes: 148
    assert len(list(ast.walk(parse_expression(sums, "x", "s").tree))) == 148
    chain = "+".join(["b"] * MAX_DEPTH)  # each term one level; 398 nodes
    assert [m.columns["stop.tolerance"] for m in derived_sweep(
        tmp_path, chain, a=(3.0,)).members()] == [2 * MAX_DEPTH, 7 * MAX_DEPTH]
    with pytest.raises(ConfigError, match="each term of a chain"):
        derived_sweep(tmp_path, chain + "+b")
    wide = "+".join(["(b*b)"] * 63)  # 63 * 6 + 62 * 2 = 502 nodes, 64 levels
    with pytest.raises(ConfigError, match=f"502 syntax nodes, more than {MAX_NODES}"):
        derived_sweep(tmp_path, wide)
    assert derived_sweep(tmp_path, "+".join(["(b*b)"] * 62), a=(3.0,)).size == 2


def test_a_derived_value_of_a_parameter_that_is_not_a_number_is_refused(tmp_path) -> None:
    with pytest.raises(ConfigError, match=r"parameter 'a' is \[1.0, 2.0\], not a number"):
        list(derived_sweep(tmp_path, "a * 3", a=([1.0, 2.0],)).members())


# ---- sizes and distributions -------------------------------------------------------

@pytest.mark.parametrize("parameter, members", [
    ({"path": "feedback.Kp", "range": {"start": 1, "stop": 2, "num": 10**9}}, "1,000,000,000"),
    ({"name": "p", "samples": 10**7, "random": {"stop.tolerance": {"uniform": [0, 1]}}},
     "10,000,000")])
def test_a_sweep_beyond_the_member_budget_is_refused_before_any_member_is_made(
        tmp_path, parameter, members) -> None:
    import tracemalloc

    tracemalloc.start()
    try:
        with pytest.raises(ConfigError) as info:
            grid(tmp_path, parameters=[parameter])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert f"this sweep has {members} members" in str(info.value)
    assert "budget of 10,000" in str(info.value) and "--max-members" in str(info.value)
    assert peak < 20e6  # nothing of the size of the sweep was made


def test_the_budget_counts_members_exactly_and_a_key_or_a_flag_raises_it(tmp_path) -> None:
    from ilc_pin.sweep.spec import MAX_MEMBERS

    def sized(n, **changes):
        return grid(tmp_path, parameters=[{"name": "x", "values": [0.0] * 10},
                                          {"name": "y", "values": [0.0] * (n // 10)}], **changes)
    assert sized(MAX_MEMBERS).size == MAX_MEMBERS == 10_000
    with pytest.raises(ConfigError, match="has 10,010 members"):
        sized(MAX_MEMBERS + 10)
    assert sized(20_000, max_members=20_000).size == 20_000
    with pytest.raises(ConfigError, match="budget of 19,990"):
        sized(20_000, max_members=19_990)
    data = sweep_data(parameters=[{"name": "x", "values": [0.0] * 10_010}])
    assert parse_sweep(data, tmp_path, "s.yaml", max_members=10_010).size == 10_010


def test_members_are_made_lazily_so_a_huge_sweep_holds_no_list_of_them(tmp_path) -> None:
    import itertools
    import tracemalloc

    tracemalloc.start()
    try:
        sweep = grid(tmp_path, max_members=10**17, parameters=[
            {"path": "feedback.Kp", "range": {"start": 1, "stop": 2, "num": 10**9}},
            {"name": "p", "samples": 10**8, "seed": 3,
             "random": {"stop.tolerance": {"uniform": [0, 1]}}}])
        first = list(itertools.islice(sweep.members(), 3))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert sweep.size == 10**17 and peak < 10e6  # a range of 10^9 values would take 8 GB
    small = grid(tmp_path, parameters=[{"path": "feedback.Kp", "values": [1.0]}, {
        "name": "p", "samples": 3, "seed": 3, "random": {"stop.tolerance": {"uniform": [0, 1]}}}])
    assert [m.columns["stop.tolerance"] for m in first] == [
        m.columns["stop.tolerance"] for m in small.members()]  # the same seeded draws


@pytest.mark.parametrize("distribution, expected", [
    ({"uniform": [-1e308, 1e308]}, "uniform: expected two finite numbers within"),
    ({"loguniform": [1e-300, 1e308]}, None), ({"uniform": [0, ".inf"]}, "finite"),
    ({"integers": [0, 2**63]}, "is too large"),  # the reader's bound, as for a config
    ({"integers": [-2**63 - 1, 0]}, "is too large"),
    ({"normal": [0.0, 1e308]}, "'stop.tolerance', sample "),
])
def test_distributions_that_numpy_cannot_draw_finitely_are_refused(tmp_path, distribution,
                                                                   expected) -> None:
    dist = {k: [float("inf") if v == ".inf" else v for v in vals]
            for k, vals in distribution.items()}
    parameter = {"name": "p", "samples": 50, "random": {"stop.tolerance": dist}}
    if expected is None:
        values = [m.columns["stop.tolerance"] for m in grid(tmp_path, parameters=[
            parameter]).members()]
        assert all(1e-300 <= v <= 1e308 for v in values)
        return
    with pytest.raises(ConfigError, match=expected.replace("(", r"\(")):
        list(grid(tmp_path, parameters=[parameter]).members())


def test_a_range_of_huge_or_non_finite_bounds_is_refused(tmp_path) -> None:
    with pytest.raises(ConfigError, match="finite numbers"):
        grid(tmp_path, parameters=[{"path": "feedback.Kp", "range": {
            "start": -1e308, "stop": 1e308, "num": 3}}])
    with pytest.raises(ConfigError, match="finite"):
        grid(tmp_path, parameters=[{"path": "feedback.Kp", "range": {
            "start": float("nan"), "stop": 1.0, "num": 3}}])


@pytest.mark.parametrize("changes, expected", [
    ({"parameters": [{"path": "feedback.Kp", "values": [1.0]},
                     {"path": "feedback.Kp", "values": [2.0, 3.0]}]},
     "'parameters[0].path' and 'parameters[1].path' both set 'feedback.Kp'"),
    ({"parameters": [{"zip": [{"path": "feedback.Kp", "values": [1.0]},
                              {"path": "feedback.Kp", "values": [2.0]}]}]},
     "'parameters[0].zip[0].path' and 'parameters[0].zip[1].path' both set 'feedback.Kp'"),
    ({"parameters": [{"path": "feedback", "values": [{"Kp": 1.0}]},
                     {"path": "feedback.Kp", "values": [2.0]}]},
     "'parameters[0].path' and 'parameters[1].path' overlap: 'feedback' and 'feedback.Kp'"),
    ({"parameters": [{"path": "feedback.Kp", "values": [2.0]},
                     {"path": "feedback", "values": [{"Kp": 1.0}]}]},
     "'parameters[0].path' and 'parameters[1].path' overlap: 'feedback.Kp' and 'feedback'"),
    ({"parameters": [{"name": "p", "samples": 2, "random": {
        "conditions.seed": {"integers": [0, 9]}}}, {"path": "conditions.seed", "values": [1]}]},
     "'parameters[0].random' and 'parameters[1].path' both set 'conditions.seed'"),
    ({"parameters": [{"path": "feedback.Kp", "values": [1.0]}, {"name": "k", "values": [2.0]}],
      "derived": {"feedback.Kp": "2 * k"}},
     "'parameters[0].path' and 'derived.feedback.Kp' both set 'feedback.Kp'"),
])
def test_two_parameters_setting_the_same_config_value_are_refused_at_load(
        tmp_path, changes, expected) -> None:
    with pytest.raises(ConfigError) as info:
        grid(tmp_path, **changes)
    assert expected in str(info.value) and "zip" in str(info.value)


def test_messages_cut_the_values_they_echo(tmp_path) -> None:
    huge = "x" * 5000
    with pytest.raises(ConfigError) as info:  # the member's values in the message
        grid(tmp_path, parameters=[{"name": "a", "values": [huge]},
                                   {"path": "time.dt", "values": ["fast"]}])
    assert "a=" + "x" * 37 + "..." in str(info.value) and len(str(info.value)) < 1000
    with pytest.raises(ConfigError) as info:  # a wrong value of the file itself
        grid(tmp_path, parameters=[{"name": huge, "samples": huge, "random": {
            "stop.tolerance": {"uniform": [0, 1]}}}])
    assert len(str(info.value)) < 1000
    with pytest.raises(ConfigError) as info:
        list(grid(tmp_path, parameters=[{"name": "a", "values": [huge]}],
                  derived={"stop.tolerance": "a * 2"}).members())
    assert len(str(info.value)) < 1000 and "parameter 'a' is 'xxx" in str(info.value)


def test_set_and_a_parameter_of_the_same_path_are_fine_the_parameter_wins(tmp_path) -> None:
    sweep = grid(tmp_path, set={"feedback.Kp": 5.0},
                 parameters=[{"path": "feedback.Kp", "values": [1.0, 2.0]}])
    assert [sweep.member_config(m).feedback.Kp for m in sweep.members()] == [1.0, 2.0]


# ---- running ----------------------------------------------------------------------

@pytest.mark.slow
def test_a_sweep_on_local_processes_writes_a_row_and_a_run_folder_per_member(tmp_path) -> None:
    sweep = grid(tmp_path)
    backend = make_backend("processes", 2)
    try:
        info = run_sweep(sweep, tmp_path / "out", backend)
    finally:
        backend.close()
    table = rows(tmp_path / "out")
    assert info["done"] == 4 and info["status"] == "finished" and len(table) == 4
    assert [r["member"] for r in table] == ["m0000", "m0001", "m0002", "m0003"]
    for r, m in zip(table, sweep.members()):
        run = load_run(tmp_path / "out" / "members" / r["member"])
        assert run.config["feedback"]["Kv"] == m.columns["feedback.Kv"]
        assert run.config["conditions"]["seed"] == m.columns["conditions.seed"]
        assert r["iterations"] == str(run.summary["iterations"]) == "3"
        assert float(r["final_J"]) == run.summary["J"][-1]
        assert float(r["best_J"]) == run.summary["best_J"] and r["status"] == "done"
        assert r["stop_reason"] == "max_iterations" and float(r["wall_time"]) > 0
    stored = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert stored["size"] == 4 and stored["columns"] == sweep.columns


@pytest.mark.slow
def test_failing_and_diverging_members_do_not_stop_the_sweep(tmp_path) -> None:
    sweep = grid(tmp_path, parameters=[{"path": "feedback.Kv", "values": [
        [50.0, 50.0], [1.0, 2.0, 3.0], [1.0e6, 1.0e6]]}])  # fine, wrong shape, unstable
    backend = make_backend("processes", 2)
    try:
        info = run_sweep(sweep, tmp_path / "out", backend)
    finally:
        backend.close()
    fine, bad, unstable = rows(tmp_path / "out")
    assert fine["status"] == "done" and fine["stop_reason"] == "max_iterations"
    assert bad["status"] == "failed" and "'feedback.Kv': expected" in bad["error"]
    assert unstable["status"] == "done" and unstable["stop_reason"] == "diverged"
    assert (info["done"], info["failed"]) == (2, 1)


def test_a_rerun_skips_finished_members_and_redoes_the_others(tmp_path) -> None:
    sweep, out = grid(tmp_path), tmp_path / "out"
    backend = make_backend("processes", 1)
    try:
        run_sweep(sweep, out, backend)
        first = results(out)
        (out / "members" / "m0002" / "member.json").unlink()  # as if killed while running
        stamp = (out / "members" / "m0001" / "member.json").stat().st_mtime_ns
        progress: list[SweepProgress] = []
        run_sweep(sweep, out, backend, on_progress=progress.append)
    finally:
        backend.close()
    assert results(out) == first
    assert (out / "members" / "m0001" / "member.json").stat().st_mtime_ns == stamp
    assert progress[-1].skipped == 3 and progress[-1].finished_now == 1


def test_an_out_folder_of_another_sweep_is_refused(tmp_path) -> None:
    backend = make_backend("processes", 1)
    try:
        run_sweep(grid(tmp_path, parameters=[{"path": "feedback.Kp", "values": [10.0]}]),
                  tmp_path / "out", backend)
        with pytest.raises(SweepError, match="holds a different sweep"):
            run_sweep(grid(tmp_path), tmp_path / "out", backend)
    finally:
        backend.close()


def test_tasks_are_submitted_in_a_bounded_window(tmp_path) -> None:
    class Counting:  # the real process pool, counting what is in flight
        def __init__(self) -> None:
            self.inner, self.most = make_backend("processes", 1), 0
            self.workers, self.local, self.live = 1, True, set()

        def submit(self, *args):
            future = self.inner.submit(*args)
            self.live = {f for f in self.live if not f.done()} | {future}
            self.most = max(self.most, len(self.live))
            return future

        def running(self, futures):
            return self.inner.running(futures)

    sweep = grid(tmp_path, parameters=[{"path": "stop.max_iterations", "values": [0] * 7}])
    counting = Counting()
    tasks = (Task(m.name, sweep.member_config(m).resolved(), tmp_path / m.name, m)
             for m in sweep.members())
    try:
        progress = SweepProgress(total=7)
        run_tasks(tasks, counting, progress, window=2)
    finally:
        counting.inner.close()
    assert progress.done == 7 and counting.most <= 2


# ---- a re-run checks the folder it continues ---------------------------------------

@pytest.fixture
def finished_inline(tmp_path):
    """A 2-member sweep run in this process (real runs), and a copy to damage."""
    sweep = grid(tmp_path, parameters=[{"path": "feedback.Kp", "values": [10.0, 20.0]}])
    run_sweep(sweep, tmp_path / "ref", InlineBackend())
    shutil.copytree(tmp_path / "ref", tmp_path / "out", symlinks=True)
    return sweep, tmp_path / "out"


def tree(folder: Path) -> dict[str, bytes | str]:
    """Every file's bytes (a link: its target) under folder, by relative path."""
    return {str(p.relative_to(folder)): (f"-> {os.readlink(p)}" if p.is_symlink() else
                                         p.read_bytes())
            for p in sorted(folder.rglob("*")) if p.is_symlink() or p.is_file()}


def flip_a_byte(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


def edit_json(path: Path, **changes) -> None:
    path.write_text(json.dumps(json.loads(path.read_text()) | changes))


M1 = Path("members/m0001")
DAMAGES = {
    "a trial deleted": (lambda o: (o / M1 / "trials/trial_0002.npz").unlink(),
                        "trials/trial_0002.npz is missing"),
    "a trial truncated": (lambda o: (o / M1 / "trials/trial_0001.npz").write_bytes(
        (o / M1 / "trials/trial_0001.npz").read_bytes()[:200]),
        "trials/trial_0001.npz changed since the member finished"),
    "a trial's byte changed": (lambda o: flip_a_byte(o / M1 / "trials/trial_0003.npz"),
                               "trials/trial_0003.npz changed"),
    "a trial added": (lambda o: shutil.copy(o / M1 / "trials/trial_0003.npz",
                                            o / M1 / "trials/trial_0004.npz"),
                      "trials/trial_0004.npz was added"),
    "the config edited": (lambda o: (o / M1 / "config.yaml").write_text(
        (o / M1 / "config.yaml").read_text().replace("Kp: 20.0", "Kp: 25.0")),
        "config.yaml changed since the member finished"),
    "the summary deleted": (lambda o: (o / M1 / "summary.json").unlink(),
                            "summary.json is missing"),
    "the row disagreeing with the summary": (
        lambda o: edit_json(o / M1 / "member.json", final_J=0.5),
        "member.json gives final_J = 0.5, its summary.json"),
    "another config's hash": (lambda o: edit_json(o / M1 / "member.json", config_sha256="0" * 64),
                              "it ran another config than this sweep now gives it"),
    "a manifest-less row and a truncated trial": (
        lambda o: (edit_json(o / M1 / "member.json", files=None),
                   (o / M1 / "trials/trial_0001.npz").write_bytes(b"PK")),
        "trial_0001.npz"),
}


@pytest.mark.parametrize("what", DAMAGES)
def test_a_rerun_runs_again_a_finished_member_whose_folder_is_damaged(
        finished_inline, what, caplog) -> None:
    from ilc_pin.sweep.integrity import damage

    sweep, out = finished_inline
    ref = out.parent / "ref"
    before = tree(ref)
    kept = (out / "members/m0000/member.json").stat().st_mtime_ns
    mutate, expected = DAMAGES[what]
    mutate(out)
    with caplog.at_level("WARNING", logger="ilc_pin.sweep.runner"):
        info = run_sweep(sweep, out, InlineBackend())
    assert (info["done"], info["failed"], info["redone"]) == (2, 0, 1)
    (warning,) = [r.getMessage() for r in caplog.records]
    assert warning.startswith("member m0001: its finished folder is damaged (") and (
        expected in warning), warning
    assert (out / "members/m0000/member.json").stat().st_mtime_ns == kept  # not run again
    redone, fresh = load_run(out / M1), load_run(ref / M1)
    assert list(redone.J) == list(fresh.J) and redone.config == fresh.config
    members = list(sweep.members())
    row = json.loads((out / M1 / "member.json").read_text())
    assert damage(out / M1, row, sweep.member_config(members[1]).resolved()) is None
    assert tree(ref) == before  # the folder a link pointed to is untouched
    assert results(out) == results(ref)


def test_a_row_without_a_manifest_is_checked_by_reading_the_whole_folder(
        finished_inline) -> None:
    from ilc_pin.sweep.integrity import damage

    sweep, out = finished_inline
    config = sweep.member_config(list(sweep.members())[1]).resolved()
    row = json.loads((out / M1 / "member.json").read_text())
    del row["files"], row["config_sha256"]  # as written before the manifest existed
    assert damage(out / M1, row, config) is None
    (out / M1 / "trials/trial_0002.npz").write_bytes(b"not a trial")
    assert "trial_0002.npz" in damage(out / M1, row, config)
    (out / M1 / "trials/trial_0002.npz").unlink()
    assert "trial_0003.npz" in damage(out / M1, row, config)  # after a gap


@pytest.mark.parametrize("content, expected", [
    ("[]", "it holds a JSON list"), ("{}", "a JSON object without its 'sweep' entry"),
    ("{\"sweep\": 3}", "without its 'sweep' entry"), ("{not json", "cannot read"),
    ("[" * 100_000 + "]" * 100_000, "cannot read"), (None, "it is not a regular file")])
def test_a_damaged_sweep_json_is_a_clear_error_and_the_folder_stays_as_it_was(
        finished_inline, capsys, content, expected) -> None:
    from ilc_pin.cli import main

    sweep, out = finished_inline
    if content is None:
        (out / "sweep.json").unlink()
        (out / "sweep.json").mkdir()
    else:
        (out / "sweep.json").write_text(content)
    before = tree(out)
    path = write(out.parent, sweep_data(parameters=[{"path": "feedback.Kp",
                                                     "values": [10.0, 20.0]}]))
    assert main(["sweep", str(path), "--out", str(out), "--backend", "processes"]) == 2
    err = capsys.readouterr().err
    assert expected in err and "Traceback" not in err and len(err.splitlines()) == 1
    assert tree(out) == before


@pytest.mark.parametrize("out, expected", [
    ("/dev/null", "/dev/null is not a folder"),
    ("/dev/null/x", "cannot use /dev/null/x as the sweep folder (Not a directory)"),
    ("/proc/x", "cannot use /proc/x as the sweep folder ("),
    ("FILE", "is not a folder"), ("LINK", "is a link"),
    ("x" * 5000, "cannot use xxxx"),
])
def test_an_out_that_cannot_hold_a_sweep_is_one_paragraph_exit_2(tmp_path, capsys, out,
                                                                 expected) -> None:
    from ilc_pin.cli import main

    (tmp_path / "FILE").write_text("mine")
    (tmp_path / "LINK").symlink_to(tmp_path / "elsewhere", target_is_directory=True)
    out = str(tmp_path / out) if out in ("FILE", "LINK") else out
    os.chdir(tmp_path)
    path = write(tmp_path, sweep_data())
    assert main(["sweep", str(path), "--out", out, "--backend", "processes"]) == 2
    err = capsys.readouterr().err
    assert expected in err and "Traceback" not in err and len(err) < 600
    assert (tmp_path / "FILE").read_text() == "mine" and not (tmp_path / "elsewhere").exists()


@pytest.mark.parametrize("linked, finished", [("", False), ("", True), ("trials", False),
                                             ("trials", True), ("config.yaml", False)])
def test_a_member_folder_that_is_or_holds_a_link_refuses_the_sweep_untouched(
        finished_inline, linked, finished) -> None:
    from ilc_pin.errors import ResultsError

    sweep, out = finished_inline
    outside = out.parent / "outside"
    shutil.copytree(out / M1 / linked, outside) if linked != "config.yaml" else shutil.copy(
        out / M1 / linked, outside)
    if not finished:  # unfinished: a resume would write through the link
        (out / M1 / "member.json").unlink()
    (out / "members/m0000/member.json").unlink()  # another member to resume: not run either
    shutil.rmtree(out / M1 / linked) if linked != "config.yaml" else (out / M1 / linked).unlink()
    (out / M1 / linked).symlink_to(outside)
    before, sweep_before = tree(outside), tree(out)
    with pytest.raises(ResultsError) as info:
        run_sweep(sweep, out, InlineBackend())
    assert "symbolic link" in str(info.value) and str(out / M1 / linked) in str(info.value)
    assert tree(outside) == before and tree(out) == sweep_before  # nothing ran, nothing moved


def test_a_member_folder_holding_a_fifo_refuses_the_sweep_without_opening_it(
        finished_inline) -> None:
    from ilc_pin.errors import ResultsError

    sweep, out = finished_inline
    (out / M1 / "member.json").unlink()
    (out / M1 / "trials/trial_0001.npz").unlink()
    os.mkfifo(out / M1 / "trials/trial_0001.npz")  # reading it would block for ever
    with pytest.raises(ResultsError, match="trial_0001.npz: it is not a regular file"):
        run_sweep(sweep, out, InlineBackend())


def test_a_failed_member_that_another_process_holds_is_not_cleared(tmp_path) -> None:
    sweep = grid(tmp_path, parameters=[{"path": "feedback.Kv", "values": [
        [50.0, 50.0], [1.0, 2.0, 3.0]]}])  # the second fails in its run
    out = tmp_path / "out"
    run_sweep(sweep, out, InlineBackend())
    folder = out / "members/m0001"
    before = tree(folder)
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time; from ilc_pin.store.lock import folder_lock\n"
        "with folder_lock(sys.argv[1], 'test'):\n print('held', flush=True); time.sleep(60)"),
        str(folder)], env=ENV, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        info = run_sweep(sweep, out, InlineBackend())
    finally:
        holder.kill()
        holder.wait(10)
    assert (info["done"], info["failed"]) == (1, 1)
    assert f"pid {holder.pid}" in rows(out)[1]["error"]
    assert {k: v for k, v in tree(folder).items() if k != ".lock"} == {
        k: v for k, v in before.items() if k != ".lock"}


@pytest.mark.slow
def test_the_exit_code_says_whether_some_or_all_members_failed(tmp_path, capsys) -> None:
    from ilc_pin.cli import main
    from ilc_pin.cli.sweep import ALL_FAILED, ALL_RAN, SOME_FAILED

    def code(kv: list, name: str) -> int:
        path = write(tmp_path, sweep_data(parameters=[{"path": "feedback.Kv", "values": kv}]))
        return main(["sweep", str(path), "--out", str(tmp_path / name), "--backend",
                     "processes", "--workers", "1"])
    fine, bad = [50.0, 50.0], [1.0, 2.0, 3.0]  # a Kv of the wrong shape fails in the run
    assert (ALL_RAN, SOME_FAILED, ALL_FAILED) == (0, 1, 4)
    assert code([fine], "fine") == ALL_RAN
    assert code([fine, bad], "some") == SOME_FAILED
    assert code([bad, bad + [4.0]], "all") == ALL_FAILED
    out = capsys.readouterr().out
    assert "0 done (0 converged), 2 failed of 2" in out


# ---- Dask ---------------------------------------------------------------------------

@pytest.mark.slow
def test_a_local_dask_cluster_gives_the_same_table_as_local_processes(tmp_path) -> None:
    pytest.importorskip("distributed")
    sweep = grid(tmp_path)
    for name, kind in (("dask", "dask"), ("processes", "processes")):
        backend = make_backend(kind, 2)
        assert backend.workers == 2
        if kind == "dask":  # the scheduler, nannies and workers listen on loopback only
            addresses = listening_addresses(os.getpid())
            assert len(addresses) >= 5 and all(a.startswith("127.0.0.1:") for a in addresses)
        try:
            run_sweep(sweep, tmp_path / name, backend)
        finally:
            backend.close()
    assert results(tmp_path / "dask") == results(tmp_path / "processes")
    assert {r["status"] for r in rows(tmp_path / "dask")} == {"done"}
    assert "2 Dask workers" in json.loads((tmp_path / "dask" / "sweep.json").read_text())[
        "backend"]


def listening_addresses(root: int) -> list[str]:
    """ip:port of every listening TCP socket of process `root` and its descendants."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    pids, todo = set(), [root]
    while todo:
        pid = todo.pop()
        pids.add(pid)
        todo += children.get(pid, [])
    inodes = set()
    for pid in pids:
        for fd in Path(f"/proc/{pid}/fd").glob("*"):
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    out = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            cols = line.split()
            if cols[3] == "0A" and cols[9] in inodes:  # LISTEN
                ip, port = cols[1].split(":")
                shown = (socket.inet_ntoa(bytes.fromhex(ip)[::-1]) if len(ip) == 8 else ip)
                out.append(f"{shown}:{int(port, 16)}")
    return out


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


@pytest.mark.slow
def test_a_sweep_runs_on_a_separately_started_dask_cluster(tmp_path) -> None:
    pytest.importorskip("distributed")
    dask = Path(sys.executable).with_name("dask")
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    started = [subprocess.Popen([str(dask), "scheduler", "--host", "127.0.0.1", "--port",
                                 str(port), "--no-dashboard"], env=ENV, cwd=tmp_path,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        for _ in range(2):
            started.append(subprocess.Popen(
                [str(dask), "worker", address, "--nthreads", "1", "--host", "127.0.0.1",
                 "--no-dashboard", "--no-nanny"], env=ENV, cwd=tmp_path,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        deadline = time.time() + 60
        while True:  # both workers registered
            import distributed

            with distributed.Client(address, timeout=10) as client:
                if len(client.nthreads()) == 2:
                    break
            assert time.time() < deadline, "the two dask workers did not register"
            time.sleep(0.5)
        result = subprocess.run([sys.executable, "-m", "ilc_pin", "sweep", str(write(
            tmp_path, sweep_data())), "--out", str(tmp_path / "out"), "--scheduler", address],
            env=ENV, capture_output=True, text=True, timeout=300)
        assert result.returncode == 0, result.stderr
        assert f"2 Dask workers (scheduler {address})" in result.stdout
        workers = {json.loads((tmp_path / "out" / "members" / m / "member.json").read_text())[
            "worker"].split(":")[1] for m in ("m0000", "m0001", "m0002", "m0003")}
        assert workers <= {str(p.pid) for p in started[1:]} and len(workers) >= 1
        assert [r["status"] for r in rows(tmp_path / "out")] == ["done"] * 4
    finally:
        for proc in reversed(started):
            stop(proc)


def write(tmp_path: Path, data: dict) -> Path:
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.mark.slow
def test_an_unreachable_scheduler_is_a_clear_error_within_seconds(tmp_path) -> None:
    pytest.importorskip("distributed")
    from ilc_pin.sweep.backends import CONNECT_TIMEOUT

    address = f"tcp://127.0.0.1:{free_port()}"
    start = time.perf_counter()
    with pytest.raises(SweepError, match=f"cannot reach the Dask scheduler at {address}"):
        make_backend("dask", scheduler=address)
    assert time.perf_counter() - start < CONNECT_TIMEOUT + 5  # the connect timeout, no hang
    result = subprocess.run([sys.executable, "-m", "ilc_pin", "sweep", str(write(
        tmp_path, sweep_data())), "--out", str(tmp_path / "out"), "--scheduler", address],
        env=ENV, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:" in result.stderr
    assert "dask scheduler" in result.stderr and not (tmp_path / "out").exists()


#: A coordinator that stops taking results after the second finished member (it blocks
#: in the progress hook, so it submits nothing more) and says so in a file: the test kills
#: it then, whatever the members' speed. The window is 2 x 2 workers: when it blocks, at
#: most 3 members are in flight and m0005 was never submitted.
HOLDING_COORDINATOR = """
import sys, time
from pathlib import Path
from ilc_pin.sweep import load_sweep, make_backend, run_sweep
sweep_file, out, kind, marker = sys.argv[1:]
def hold_after_two(p):
    if p.last is not None and p.finished_now == 2:
        Path(marker).write_text(str(p.finished_now))
        time.sleep(3600)  # the test kills this process here
run_sweep(load_sweep(sweep_file), out, make_backend(kind, 2), on_progress=hold_after_two)
"""


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["processes", "dask"])
def test_a_killed_coordinator_loses_no_finished_member(tmp_path, backend) -> None:
    if backend == "dask":
        pytest.importorskip("distributed")
    data = sweep_data(set={"stop.max_iterations": 10, "stop.tolerance": 1e-12},
                      parameters=[{"path": "feedback.Kp", "values": [10.0 + i for i in range(6)]}])
    path, out, marker = write(tmp_path, data), tmp_path / "out", tmp_path / "holding"
    coordinator = subprocess.Popen([sys.executable, "-c", HOLDING_COORDINATOR, str(path),
                                    str(out), backend, str(marker)], env=ENV,
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    members = out / "members"
    try:
        deadline = time.time() + 120
        while not marker.exists():
            assert time.time() < deadline and coordinator.poll() is None
            time.sleep(0.05)
    finally:
        coordinator.send_signal(signal.SIGKILL)
        coordinator.wait(10)
    time.sleep(1.5)  # the workers notice their coordinator is gone and stop
    finished = {p.parent.name: p.read_text() for p in members.glob("*/member.json")}
    assert 2 <= len(finished) <= 5 and "m0005" not in finished
    cmd = [sys.executable, "-m", "ilc_pin", "sweep", str(path), "--out", str(out),
           "--workers", "2", "--backend", backend]
    again = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    table = rows(out)
    assert [r["status"] for r in table] == ["done"] * 6
    for name, text in finished.items():  # kept, not run again
        assert (members / name / "member.json").read_text() == text
    assert all(r["iterations"] == "10" for r in table)
    assert "damaged" not in again.stderr


@pytest.mark.slow
def test_a_member_whose_folder_another_process_holds_fails_without_writing(tmp_path) -> None:
    from ilc_pin.store.lock import folder_lock

    sweep = grid(tmp_path, parameters=[{"path": "feedback.Kp", "values": [10.0]}])
    out, folder = tmp_path / "out", tmp_path / "out" / "members" / "m0000"
    backend = make_backend("processes", 1)
    try:
        run_sweep(sweep, out, backend)
        (folder / "member.json").unlink()  # unfinished, as after a kill
        before = sorted(p.stat().st_mtime_ns for p in folder.rglob("*.npz"))
        with folder_lock(folder):  # this process is "another writer"
            info = run_sweep(sweep, out, backend)
    finally:
        backend.close()
    (row,) = rows(out)
    assert info["failed"] == 1 and row["status"] == "failed" and "m0000" in row["error"]
    assert sorted(p.stat().st_mtime_ns for p in folder.rglob("*.npz")) == before


# ---- command line, progress, figures -----------------------------------------------

@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory) -> Path:
    """An 8-member sweep (Kp x Kv x 2 random plants) run through the CLI, piped."""
    tmp = tmp_path_factory.mktemp("sweep")
    data = sweep_data(set={"stop.max_iterations": 6, "stop.tolerance": 0.004}, parameters=[
        {"path": "feedback.Kp", "values": [10.0, 30.0]},
        {"path": "feedback.Kv", "values": [[50.0, 50.0], [5.0, 5.0]]},
        {"name": "plant", "samples": 2, "seed": 1, "random": {
            "conditions.noise.q_std": {"uniform": [0.0, 1.0e-3]}}}])
    result = subprocess.run([sys.executable, "-m", "ilc_pin", "sweep", str(write(tmp, data)),
                             "--out", str(tmp / "out"), "--workers", "2", "--backend",
                             "processes"], env=ENV, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    (tmp / "stdout.txt").write_text(result.stdout)
    return tmp / "out"


@pytest.mark.slow
def test_piped_output_has_one_line_per_member_and_no_bar(finished_sweep) -> None:
    out = (finished_sweep.parent / "stdout.txt").read_text()
    lines = out.splitlines()
    assert "\r" not in out and "ETA" not in out
    assert lines[0].startswith("sweep grid: 8 members on 2 local processes")
    members = sorted(ln.split(" ")[0] for ln in lines if ln.startswith("m00"))
    assert members == [f"m{i:04d}" for i in range(8)]
    assert "feedback.Kp=10.0, feedback.Kv=[50.0, 50.0], plant=0]" in out
    assert lines[-1].startswith("8 done (") and "0 failed of 8" in lines[-1]
    # a Monte Carlo sweep reports the fraction converged per setting of the others
    table = rows(finished_sweep)
    for kp in ("10.0", "30.0"):
        group = [r for r in table if r["feedback.Kp"] == kp and r["feedback.Kv"] == "[50.0, 50.0]"]
        n = sum(r["stop_reason"] == "converged" for r in group)
        assert f"feedback.Kp={kp}, feedback.Kv=[50.0, 50.0]: {n}/2 converged" in out


def test_the_bar_counts_done_failed_running_and_gives_an_eta() -> None:
    from ilc_pin.cli.sweep import bar

    p = SweepProgress(total=10, done=3, failed=1, running=2, elapsed=8.0, finished_now=4)
    assert bar(p, width=10) == "[####......] 3/10 done, 1 failed, 2 running, ETA 12s"
    assert bar(SweepProgress(total=4), width=4).endswith("ETA --")
    slow = SweepProgress(total=100, done=1, elapsed=65.0, finished_now=1)
    assert bar(slow).endswith("ETA 107m15s")


@pytest.mark.slow
def test_plot_of_a_sweep_folder_draws_heatmaps_curves_and_the_converged_fraction(
        finished_sweep, tmp_path) -> None:
    from ilc_pin.plots.sweep import _cell, heatmap_axes
    from ilc_pin.sweep.report import convergence_by_setting, load_sweep_result

    result = subprocess.run([sys.executable, "-m", "ilc_pin", "plot", str(finished_sweep),
                             "--out", str(tmp_path)], env=ENV, capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stderr
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    assert names == ["J_curves.png", "converged.png", "heatmap_J.png", "heatmap_iterations.png"]
    assert all(p.stat().st_size > 10_000 for p in tmp_path.glob("*.png"))
    loaded = load_sweep_result(finished_sweep)
    assert heatmap_axes(loaded) == ("feedback.Kp", "feedback.Kv")
    cell = [r for r in loaded.rows if r["feedback.Kp"] == "10.0" and r["feedback.Kv"] ==
            "[50.0, 50.0]"]
    converged = [int(r["iterations"]) for r in cell if r["stop_reason"] == "converged"]
    value, label = _cell(cell, "iterations")
    if converged:
        assert value == statistics.median(converged) and label.startswith(f"{value:g}")
    else:
        assert value != value and label  # NaN, labelled with how they stopped
    groups = convergence_by_setting(loaded)
    assert len(groups) == 4 and sum(g["members"] for g in groups) == 8


def test_bad_input_on_the_command_line_exits_2_with_one_paragraph(tmp_path, capsys) -> None:
    from ilc_pin.cli import main

    cases = {"empty grid": (sweep_data(parameters=[{"path": "feedback.Kp", "values": []}]),
                            "'parameters[0].values' is empty"),
             "unknown path": (sweep_data(set={"stop.tolerence": 1.0}),
                              "unknown key 'tolerence' in 'stop'"),
             "bad name": (sweep_data(name="../elsewhere"), "must be a plain folder name")}
    for what, (data, expected) in cases.items():
        assert main(["sweep", str(write(tmp_path, data)), "--out", str(tmp_path / "o")]) == 2

        err = capsys.readouterr().err
        assert expected in err and "Traceback" not in err, what
    assert not (tmp_path / "o").exists()
    assert main(["sweep", str(tmp_path / "missing.yaml")]) == 2
    assert "sweep file not found" in capsys.readouterr().err


@pytest.mark.slow
def test_without_dask_the_sweep_falls_back_to_local_processes(tmp_path) -> None:
    """As on a machine without the `dask` extra: importing distributed fails."""
    blocked = ("import sys; sys.modules['distributed'] = None; from ilc_pin.cli import main; "
               "sys.exit(main(sys.argv[1:]))")
    path = write(tmp_path, sweep_data(parameters=[{"path": "feedback.Kp", "values": [10.0]}]))
    result = subprocess.run([sys.executable, "-c", blocked, "sweep", str(path), "--out",
                             str(tmp_path / "out"), "--workers", "1"], env=ENV,
                            capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "on 1 local process," in result.stdout and rows(tmp_path / "out")[0]["status"] == "done"
    again = subprocess.run([sys.executable, "-c", blocked, "sweep", str(path), "--scheduler",
                            "tcp://127.0.0.1:1"], env=ENV, capture_output=True, text=True,
                           timeout=300, cwd=tmp_path)
    assert again.returncode == 2 and "needs Dask: pip install 'ilc_pin[dask]'" in again.stderr


@pytest.mark.parametrize("path", ["feedback." + "K" * 5000, "x" * 5000,
                                  "feedback.Kv" + "[0]" * 2000])
def test_a_long_sweep_path_is_echoed_cut_in_a_short_message(tmp_path, path):
    with pytest.raises(ConfigError) as err:
        grid(tmp_path, parameters=[{"path": path, "values": [1.0, 2.0]}])
    assert len(str(err.value)) < 900 and "characters)" in str(err.value), str(err.value)
