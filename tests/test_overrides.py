"""Overrides (`ilc-pin run --set PATH=VALUE`): dotted paths and indices, YAML values,
validated like the file, recorded in the result; unknown parts named with what exists."""

from __future__ import annotations

import subprocess
import sys

import pytest
import yaml

from conftest import PAPER, ROOT
from ilc_pin import ConfigError, load_config
from ilc_pin.cli import main
from ilc_pin.config.sections import Config
from ilc_pin.config.overrides import format_value, parse_path, parse_value, set_path

NOILC = ROOT / "configs" / "noilc" / "ex1b_noilc.yaml"


def test_a_path_splits_into_keys_and_indices() -> None:
    assert parse_path("learning.updates[0].R") == ["learning", "updates", 0, "R"]
    assert parse_path("learning.updates[1].L[0][2]") == ["learning", "updates", 1, "L", 0, 2]


@pytest.mark.parametrize("bad", ["", "a..b", "a[x]", "a.[0]", "0a", "a b"])
def test_a_malformed_path_is_a_config_error(bad) -> None:
    with pytest.raises(ConfigError, match="not a config path"):
        parse_path(bad)


def test_values_are_yaml_and_exponents_are_numbers() -> None:
    assert parse_value("[400, 400]") == [400, 400]
    assert parse_value("1e-6") == 1e-6 and isinstance(parse_value("-2E+3"), float)
    assert parse_value("{law: 2, operator: b}") == {"law": 2, "operator": "b"}
    assert parse_value("null") is None and parse_value("pd") == "pd"


@pytest.mark.parametrize("value", [1e-6, 0.1, 3, [1.5, -2e-9], {"a": [1, 2]}, "x y", None, True])
def test_a_formatted_value_reads_back_to_itself(value) -> None:
    assert parse_value(format_value(value)) == value


def test_overrides_set_nested_values_and_list_entries() -> None:
    cfg = load_config(NOILC, ["feedback.Kp=[400, 400]", "learning.updates[0].R=1e-6",
                              "stop.max_iterations=3"])
    assert cfg.feedback.Kp == [400.0, 400.0]
    assert cfg.learning.updates[0].R == 1e-6 and cfg.stop.max_iterations == 3
    assert cfg.overrides == ["feedback.Kp=[400, 400]", "learning.updates[0].R=1e-6",
                             "stop.max_iterations=3"]
    untouched = load_config(NOILC)
    assert cfg.time == untouched.time and cfg.feedback.Kv == untouched.feedback.Kv


def test_a_section_the_file_leaves_out_is_created() -> None:
    cfg = load_config(PAPER / "ex1b_law2b.yaml", ["conditions.noise.q_std=1e-4"])
    assert cfg.conditions is not None and cfg.conditions.noise.q_std == 1e-4
    assert load_config(PAPER / "ex1b_law2b.yaml").conditions is None


@pytest.mark.parametrize("override, expected", [
    ("feedback.Kpp=1", "unknown key 'Kpp' in 'feedback' (did you mean 'Kp'?); the keys "
                       "there are: type, Kp, Kv, Kd, Kn"),
    ("learnin.updates[0].L=1", "unknown key 'learnin' at the top level (did you mean "
                               "'learning'?)"),
    ("learning.updates[3].L=1", "index [3] is out of range: 'learning.updates' has 1 entry"),
    ("learning.updates[0].R=1", "unknown key 'R' in 'learning.updates[0]'"),
    ("time.dt.x=1", "'time.dt' is 0.005, not a mapping"),
    ("feedback[0]=1", "'feedback' is not a list"),
])
def test_an_unknown_path_part_is_named_with_what_exists_there(override, expected) -> None:
    with pytest.raises(ConfigError) as info:
        load_config(PAPER / "ex1b_law2b.yaml", [override])
    assert expected in str(info.value)


def test_a_wrong_type_is_a_validation_error_naming_the_field() -> None:
    with pytest.raises(ConfigError, match=r"'time\.dt'"):
        load_config(PAPER / "ex1b_law2b.yaml", ["time.dt=fast"])
    with pytest.raises(ConfigError, match=r"'stop\.max_iterations'.*greater than or equal"):
        load_config(PAPER / "ex1b_law2b.yaml", ["stop.max_iterations=-1"])


def test_the_keys_of_the_chosen_union_member_are_the_ones_checked() -> None:
    data = yaml.safe_load(NOILC.read_text())
    set_path(data, "learning.updates[0].solver", "lifted", Config)  # norm-optimal has it
    with pytest.raises(ConfigError, match="unknown key 'solver'"):
        set_path(yaml.safe_load((PAPER / "ex1b_law2b.yaml").read_text()),
                 "learning.updates[0].solver", "lifted", Config)


def test_run_set_records_the_overrides_in_the_result(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    assert main(["run", str(PAPER / "ex1b_law2b.yaml"), "--out", str(out), "--quiet",
                 "--set", "stop.max_iterations=2", "--set", "feedback.Kv=[40, 40]"]) == 0
    stored = yaml.safe_load((out / "config.yaml").read_text())
    assert stored["overrides"] == ["stop.max_iterations=2", "feedback.Kv=[40, 40]"]
    assert stored["stop"]["max_iterations"] == 2 and stored["feedback"]["Kv"] == [40.0, 40.0]
    assert "after 2 iterations" in capsys.readouterr().out
    # the resolved config loads again as it is, and resumes the same run
    assert load_config(out / "config.yaml").resolved() == stored


def test_a_bad_override_exits_2_with_one_paragraph() -> None:
    result = subprocess.run([sys.executable, "-m", "ilc_pin", "run", str(PAPER / "ex1b_law2b.yaml"),
                             "--set", "feedback.Kvv=3"], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "unknown key 'Kvv' in 'feedback'" in result.stderr


@pytest.mark.parametrize("override", ["a" * 5000 + "=1", "feedback." + "b" * 5000 + "=2",
                                      "feedback.Kp=" + "[" * 3000, "=" + "x" * 5000,
                                      "feedback" + "." * 5000 + "=1"])
def test_a_long_override_is_echoed_cut_to_a_short_message(override) -> None:
    with pytest.raises(ConfigError) as info:
        load_config(NOILC, [override])
    message = str(info.value)
    assert len(message) < 800, message
    assert "characters)" in message
