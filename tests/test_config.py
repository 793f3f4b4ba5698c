"""Strict config validation: every mistake names its field and what was expected."""

from __future__ import annotations

import pytest

from conftest import PAPER, paper_config
from ilc_pin.config.sections import load_config, parse_config
from ilc_pin.errors import ConfigError
from ilc_pin.experiment import build_experiment


def error_of(data) -> str:
    with pytest.raises(ConfigError) as info:
        build_experiment(parse_config(data))
    return str(info.value)


@pytest.mark.parametrize("path", sorted(PAPER.glob("**/*.yaml")) + sorted(
    PAPER.parent.glob("*.yaml")), ids=lambda p: p.stem)
def test_every_shipped_config_is_valid(path) -> None:
    cfg = load_config(path)
    assert cfg.name == path.stem
    assert load_config(path).resolved() == cfg.resolved()


def test_a_misspelt_key_is_named_with_a_suggestion() -> None:
    data = paper_config("ex1b_law2b")
    data["feedback"]["Kpp"] = data["feedback"].pop("Kp")
    msg = error_of(data)
    assert "unknown key 'Kpp' in 'feedback'" in msg and "did you mean 'Kp'" in msg


def test_a_misspelt_top_level_key_lists_the_allowed_ones() -> None:
    data = paper_config("ex1b_law2b", refrence={})
    assert "unknown key 'refrence'" in error_of(data) and "reference" in error_of(data)


def test_a_key_inside_a_list_item_is_named_by_index() -> None:
    data = paper_config("ex1b_law2b")
    data["learning"]["updates"][0]["gain"] = 1
    assert "'learning.updates[0]'" in error_of(data)


def test_a_wrong_type_names_the_field() -> None:
    data = paper_config("ex1b_law2b")
    data["time"]["dt"] = "fast"
    assert "'time.dt'" in error_of(data)


def test_a_gain_matrix_of_the_wrong_shape_says_the_expected_shape() -> None:
    data = paper_config("ex1b_law2b")
    data["learning"]["updates"][0]["L"] = [[500.0, 0.0, 50.0], [0.0, 500.0, 0.0]]
    msg = error_of(data)
    assert "'learning.updates[0].L'" in msg and "2x4 matrix" in msg and "(2, 3)" in msg


def test_a_negative_sample_time_is_rejected() -> None:
    data = paper_config("ex1b_law2b", time={"dt": -0.005, "T": 0.5})
    assert "'time.dt'" in error_of(data) and "greater than 0" in error_of(data)


def test_T_must_be_a_multiple_of_dt() -> None:
    data = paper_config("ex1b_law2b", time={"dt": 0.005, "T": 0.5013})
    assert "not a multiple of dt" in error_of(data)


@pytest.mark.parametrize("time, says", [
    ({"dt": 1e308, "T": 0.5}, "dt = 1e+308 s is longer than 1 s"),  # overflowed the sub-steps
    ({"dt": 1.5, "T": 3.0}, "dt = 1.5 s is longer than 1 s"),
    ({"dt": 1.0, "T": 1.0}, None),  # the bound itself is allowed
    ({"dt": 0.5, "T": 0.25}, "T = 0.25 s is shorter than dt = 0.5 s"),
    ({"dt": 1e-300, "T": 0.5}, "samples per trial"),
])
def test_an_absurd_sample_time_is_a_config_error(time, says) -> None:
    data = paper_config("ex1b_law2b", time=time)
    if says is None:
        assert parse_config(data).time.N == round(time["T"] / time["dt"])
    else:
        assert says in error_of(data)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_numbers_are_rejected_with_their_path(bad) -> None:
    data = paper_config("ex1b_law2b")
    data["feedback"]["Kv"] = [50.0, bad]
    assert "'feedback.Kv[1]' must be a finite number" in error_of(data)


def test_yaml_is_loaded_safely(tmp_path) -> None:
    path = tmp_path / "evil.yaml"
    path.write_text("name: !!python/object/apply:os.system ['echo hacked']\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(path)


def test_an_operator_field_that_does_not_belong_to_it_is_an_error() -> None:
    data = paper_config("ex1b_law2b")
    data["learning"]["updates"][0]["Q"] = [[1.0]]
    assert "does not use ['Q']" in error_of(data)


def test_an_unknown_reference_type_lists_the_types() -> None:
    data = paper_config("ex1b_law2b")
    data["reference"]["type"] = "spiral"
    assert "'circle', 'ramp_step', 'cosine'" in error_of(data)


def test_the_reference_start_and_q0_must_agree() -> None:
    data = paper_config("ex1b_law2b", initial_state={"q0": [0.0, 0.0]})
    assert "differs from the reference start" in error_of(data)


def test_a_start_vector_of_the_wrong_length_is_named() -> None:
    data = paper_config("ex1b_law2b")
    data["reference"]["start"] = [1.0, -1.0, 0.0]
    assert "'reference.start': expected 2 values" in error_of(data)


def test_relative_urdf_paths_are_resolved_against_the_config_file(tmp_path) -> None:
    urdf = PAPER.parent.parent / "robots" / "planar_2link.urdf"
    (tmp_path / "arm.urdf").write_text(urdf.read_text())
    data = paper_config("ex1b_law2b")
    data["robot"]["source"] = "arm.urdf"
    import yaml

    (tmp_path / "c.yaml").write_text(yaml.safe_dump(data))
    cfg = load_config(tmp_path / "c.yaml")
    assert cfg.robot.source == str(tmp_path / "arm.urdf")
    assert build_experiment(cfg).robot.nv == 2


@pytest.mark.parametrize("path", sorted(PAPER.glob("**/*.yaml")) + sorted(
    PAPER.parent.glob("*.yaml")), ids=lambda p: p.stem)
def test_a_resolved_config_loads_again_to_the_same_config(path) -> None:
    cfg = load_config(path)
    again = parse_config(cfg.resolved())
    assert again == cfg
