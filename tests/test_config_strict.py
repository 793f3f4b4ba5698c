"""Strict configs: booleans and strings are not numbers, a float is not an integer, keys
appear once, matrices are rectangular, and messages name the field without echoing
megabytes."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from conftest import PAPER, paper_config
from ilc_pin.config.sections import load_config, parse_config
from ilc_pin.errors import ConfigError
from ilc_pin.experiment import build_experiment

SHIPPED = sorted(PAPER.glob("**/*.yaml")) + sorted(PAPER.parent.glob("*.yaml"))


def error_of(data) -> str:
    with pytest.raises(ConfigError) as info:
        build_experiment(parse_config(data))
    return str(info.value)


def file_error(tmp_path: Path, text: str | bytes) -> str:
    path = tmp_path / "c.yaml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(ConfigError) as info:
        load_config(path)
    return str(info.value)


@pytest.mark.parametrize("section, key, value", [
    ("feedback", "Kp", [True, 10]),
    ("stop", "tolerance", True),
    ("stop", "max_iterations", True),
    ("time", "dt", "0.005"),
    ("reference", "start", ["1e3", 0.0]),
    ("stop", "max_iterations", 2.0),
])
def test_booleans_strings_and_floats_are_not_numbers_or_integers(section, key, value) -> None:
    data = paper_config("ex1b_law2b")
    data.setdefault(section, {})[key] = value
    msg = error_of(data)
    assert f"'{section}.{key}" in msg


def test_law_true_is_not_law_1() -> None:
    data = paper_config("ex1b_law2b")
    data["learning"]["updates"][0]["law"] = True
    msg = error_of(data)
    assert "'learning.updates[0].law'" in msg and "boolean" in msg


def test_an_integer_is_still_a_float() -> None:
    data = paper_config("ex1b_law2b", time={"dt": 1, "T": 2})
    assert parse_config(data).time.dt == 1.0


def test_a_number_written_1e_minus_3_is_a_number(tmp_path: Path) -> None:
    text = (PAPER / "ex1b_law2b.yaml").read_text().replace("dt: 0.005", "dt: 5e-3")
    assert "5e-3" in text
    path = tmp_path / "c.yaml"
    path.write_text(text)
    assert load_config(path).time.dt == 0.005


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_a_resolved_config_loads_again(path: Path, tmp_path: Path) -> None:
    cfg = load_config(path)
    again = tmp_path / "config.yaml"
    again.write_text(yaml.safe_dump(cfg.resolved(), sort_keys=False))
    assert load_config(again).resolved() == cfg.resolved()


def test_a_duplicate_key_names_the_key_and_both_lines(tmp_path: Path) -> None:
    text = (PAPER / "ex1b_law2b.yaml").read_text()
    lines = text.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith("time:"))
    lines[i] = "time: {dt: 0.005, T: 0.5,\n  dt: 0.01}"
    msg = file_error(tmp_path, "\n".join(lines) + "\n")
    assert "duplicate key 'dt'" in msg and f"lines {i + 1} and {i + 2}" in msg


def test_a_second_section_of_the_same_name_is_an_error(tmp_path: Path) -> None:
    text = (PAPER / "ex1b_law2b.yaml").read_text() + "stop: {max_iterations: 1}\n"
    assert "duplicate key 'stop'" in file_error(tmp_path, text)


def test_a_merge_key_may_be_overridden(tmp_path: Path) -> None:
    text = (PAPER / "ex1b_law2b.yaml").read_text()
    text = text.replace("time:", "base: &b {dt: 0.01, T: 0.5}\ntime:", 1)
    path = tmp_path / "c.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match="unknown key 'base'"):  # the merge itself is fine
        load_config(path)


@pytest.mark.parametrize("field, value", [
    ("Kp", [[1.0, 0.0], [0.0]]),
    ("Kv", [[1.0, 0.0], []]),
    ("Kp", [[]]),
])
def test_a_ragged_gain_matrix_is_a_shape_error_naming_the_field(field, value) -> None:
    data = paper_config("ex1b_law2b")
    data["feedback"] = {"type": "pd", "Kp": 1.0, "Kv": 1.0, field: value}
    msg = error_of(data)
    assert f"'feedback.{field}'" in msg and "rows of equal" in msg


def test_a_ragged_learning_matrix_is_a_shape_error_naming_the_field() -> None:
    data = paper_config("ex1b_law2b")
    data["learning"]["updates"][0]["L"] = [[1.0, 2.0, 3.0, 4.0], [1.0]]
    assert "'learning.updates[0].L'" in error_of(data)


def test_a_ragged_weight_of_norm_optimal_is_a_shape_error() -> None:
    data = paper_config("ex1b_law2b")
    data["learning"]["updates"] = [{"law": "norm_optimal", "Q": [[1.0], [1.0, 2.0]], "R": 1.0}]
    assert "'learning.updates[0].Q'" in error_of(data)


@pytest.mark.parametrize("text, says", [
    ("a: &a [*a]\n", "recursive"),
    ("r: &r {self: *r}\n", "recursive"),
    ("x: " + "[" * 500 + "]" * 500 + "\n", "nested more than"),
    ("x: !!int 'abc'\n", "cannot read the value 'abc'"),
])
def test_yaml_that_recursed_is_a_clean_error(tmp_path: Path, text: str, says: str) -> None:
    assert says in file_error(tmp_path, text)


def test_an_alias_bomb_is_refused_quickly(tmp_path: Path) -> None:
    lines = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    for k in range(1, 10):
        lines.append(f"a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * 10) + "]")
    assert "expands to more than" in file_error(tmp_path, "\n".join(lines) + "\n")


def test_a_file_that_is_not_utf8_is_a_clean_error(tmp_path: Path) -> None:
    assert "not UTF-8" in file_error(tmp_path, b"name: caf\xe9\n")


@pytest.mark.parametrize("text, says", [
    ("when: 2024-01-01\n", "date"),
    ("? [1]\n: x\n", "unhashable"),
    ("1: x\n", "key 1 is not a string"),
    ("x: 123456789012345678901234567890\n", "too large"),
    ("x: !!binary aGVsbG8=\n", "bytes"),
])
def test_yaml_values_that_are_not_config_values_are_named(tmp_path: Path, text, says) -> None:
    assert says in file_error(tmp_path, text)


@pytest.mark.parametrize("time", [{"dt": 0.5, "T": 1e308}, {"dt": 1e-300, "T": 0.5}])
def test_a_huge_number_of_samples_is_refused(time) -> None:
    msg = error_of(paper_config("ex1b_law2b", time=time))
    assert "'time'" in msg and "samples per trial" in msg


def test_a_joint_locked_twice_is_named() -> None:
    data = paper_config("ex1b_law2b")
    data["robot"]["locked_joints"] = ["joint1", "joint1"]
    assert "'joint1' more than once" in error_of(data)


@pytest.mark.parametrize("source, says", [("x" * 5000 + ".urdf", "4096"),
                                          ("robot\x00.urdf", "NUL")])
def test_a_robot_source_too_long_or_with_nul_is_refused(source, says) -> None:
    data = paper_config("ex1b_law2b")
    data["robot"]["source"] = source
    assert "'robot.source'" in error_of(data) and says in error_of(data)


def test_a_missing_reference_type_lists_the_choices() -> None:
    data = paper_config("ex1b_law2b")
    del data["reference"]["type"]
    msg = error_of(data)
    assert "'reference.type'" in msg and "'circle', 'ramp_step', 'cosine'" in msg
    assert "Unable to extract tag" not in msg


def test_a_misspelt_reference_type_suggests_the_closest() -> None:
    data = paper_config("ex1b_law2b")
    data["reference"]["type"] = "circel"
    assert "did you mean 'circle'" in error_of(data)


def test_a_misspelt_law_suggests_the_closest_and_lists_the_laws() -> None:
    data = paper_config("ex1b_law2b")
    data["learning"]["updates"][0]["law"] = "norm_optimall"
    msg = error_of(data)
    assert "'learning.updates[0].law'" in msg and "did you mean 'norm_optimal'" in msg
    assert "1, 2, 'norm_optimal'" in msg


def test_a_megabyte_value_is_not_echoed_whole() -> None:
    data = paper_config("ex1b_law2b")
    data["time"]["dt"] = "x" * 1_000_000
    msg = error_of(data)
    assert "'time.dt'" in msg and len(msg) < 1000


def test_a_megabyte_unknown_key_is_not_echoed_whole() -> None:
    data = paper_config("ex1b_law2b")
    data["y" * 1_000_000] = 1
    assert len(error_of(data)) < 1000


@pytest.mark.parametrize("factor", [0.5, 1.0])
def test_a_J_factor_of_at_most_1_is_refused(factor) -> None:
    data = paper_config("ex1b_law2b")
    data["stop"]["J_factor"] = factor
    assert "'stop.J_factor'" in error_of(data)


@pytest.mark.parametrize("section", ["robot", "initial_u_ff"])
def test_a_path_with_a_too_long_file_name_is_a_config_error(tmp_path: Path, section) -> None:
    data = paper_config("ex1b_law2b")
    if section == "robot":
        data["robot"]["source"] = "a" * 300 + ".urdf"
    else:
        data["learning"]["initial_u_ff"] = "b" * 300 + ".npy"
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="too long"):
        build_experiment(load_config(path))
