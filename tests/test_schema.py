"""The in-house validator of config sections (ilc_pin/schema.py): its strict rules, its
error records, and the value semantics of a section (frozen, copied, dumped, pickled)."""

from __future__ import annotations

import copy
import pickle
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import pytest

from ilc_pin.config.sections import Config, parse_config
from ilc_pin.config.safe_yaml import read_yaml_file
from ilc_pin.config.schema import (AfterValidator, Field, PlainValidator, PositiveFloat,
                                   PositiveInt, Section, SchemaError, section_validator)

ROOT = Path(__file__).resolve().parent.parent


def _rows(value: Any) -> Any:
    if isinstance(value, list) and value and isinstance(value[0], list) \
            and len({len(r) for r in value}) > 1:
        raise ValueError("ragged")
    return value


class Inner(Section):
    kind: Literal["a"]
    x: float = 1.0


class Other(Section):
    kind: Literal["b"]
    n: PositiveInt


class Box(Section):
    """Every kind of annotation the config uses."""

    name: str
    size: PositiveFloat
    count: Annotated[int, Field(ge=0, le=8)] = 2
    flag: bool = False
    ratio: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.5
    gain: Annotated[Union[float, list[float], list[list[float]]], AfterValidator(_rows)] = 0.0
    mode: Union[Literal["auto"], PositiveInt] = "auto"
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tags: dict[str, PositiveFloat] = {}
    items: list[int] = []
    part: Annotated[Union[Inner, Other], Field(discriminator="kind")] | None = None
    raw: Annotated[Any, PlainValidator(lambda v: v if v != "bad" else int("x"))] = None
    nested: list["Box"] | None = None

    @section_validator(mode="after")
    def _check(self) -> "Box":
        if self.name == "forbidden":
            raise ValueError("that name is taken")
        return self


def errors(data: dict[str, Any]) -> list[dict[str, Any]]:
    with pytest.raises(SchemaError) as info:
        Box.validate(data)
    return info.value.problems()


def kinds(data: dict[str, Any]) -> list[tuple[Any, ...]]:
    return [(e["type"], e["loc"]) for e in errors(data)]


def test_a_valid_section_converts_integers_to_floats_and_fills_defaults() -> None:
    box = Box.validate({"name": "b", "size": 2, "point": [1, 2, 3],
                              "part": {"kind": "b", "n": 3}, "nested": [{"name": "c", "size": 1}]})
    assert box.size == 2.0 and isinstance(box.size, float)
    assert box.point == (1.0, 2.0, 3.0) and box.count == 2 and box.mode == "auto"
    assert isinstance(box.part, Other) and box.part.n == 3
    assert isinstance(box.nested[0], Box) and box.nested[0].size == 1.0
    assert box.fields_given == {"name", "size", "point", "part", "nested"}


@pytest.mark.parametrize("value, kind", [
    (True, "float_type"), ("1", "float_type"), (None, "float_type"),
    (float("inf"), "finite_number"), (float("nan"), "finite_number"), (0, "greater_than")])
def test_numbers_are_strict_and_finite(value: Any, kind: str) -> None:
    assert kinds({"name": "b", "size": value}) == [(kind, ("size",))]


@pytest.mark.parametrize("value, kind", [
    (2.0, "int_type"), (True, "int_type"), ("2", "int_type"), (-1, "greater_than_equal"),
    (9, "less_than_equal")])
def test_an_integer_is_not_a_float_a_boolean_or_a_string(value: Any, kind: str) -> None:
    assert kinds({"name": "b", "size": 1, "count": value}) == [(kind, ("count",))]


def test_strings_and_booleans_are_not_interchangeable() -> None:
    assert kinds({"name": 3, "size": 1, "flag": "yes"}) == [
        ("string_type", ("name",)), ("bool_type", ("flag",))]


def test_missing_and_unknown_keys_are_named() -> None:
    assert kinds({"size": 1, "colour": "red"}) == [
        ("missing", ("name",)), ("extra_forbidden", ("colour",))]
    assert kinds([1, 2]) == [("model_type", ())]  # type: ignore[arg-type]


def test_bounds_say_what_they_are() -> None:
    (err,) = errors({"name": "b", "size": 1, "ratio": 1.0})
    assert err["msg"] == "Input should be less than 1" and err["ctx"] == {"lt": 1.0}
    (err,) = errors({"name": "b", "size": -0.5})
    assert err["msg"] == "Input should be greater than 0"


def test_a_union_reports_every_member_and_a_validator_its_message() -> None:
    found = kinds({"name": "b", "size": 1, "mode": "x"})
    assert [k for k, _ in found] == ["literal_error", "int_type"]
    assert all(loc[0] == "mode" and len(loc) == 2 for _, loc in found)
    (err,) = errors({"name": "b", "size": 1, "gain": [[1.0, 2.0], [3.0]]})
    assert err["type"] == "value_error" and err["msg"] == "Value error, ragged"
    (err,) = errors({"name": "b", "size": 1, "raw": "bad"})
    assert err["type"] == "value_error" and err["loc"] == ("raw",)


def test_tuples_lists_and_dicts() -> None:
    assert kinds({"name": "b", "size": 1, "point": [1, 2]}) == [("missing", ("point", 2))]
    assert kinds({"name": "b", "size": 1, "point": [1, 2, 3, 4]}) == [("too_long", ("point",))]
    assert kinds({"name": "b", "size": 1, "point": 3}) == [("tuple_type", ("point",))]
    assert kinds({"name": "b", "size": 1, "items": [1, "x"]}) == [("int_type", ("items", 1))]
    assert kinds({"name": "b", "size": 1, "tags": {"a": -1}}) == [("greater_than", ("tags", "a"))]
    assert kinds({"name": "b", "size": 1, "tags": [1]}) == [("dict_type", ("tags",))]


def test_a_tagged_union_picks_its_member_by_the_tag() -> None:
    assert kinds({"name": "b", "size": 1, "part": {"kind": "b", "n": 0}}) == [
        ("greater_than", ("part", "b", "n"))]
    (err,) = errors({"name": "b", "size": 1, "part": {"kind": "c"}})
    assert err["type"] == "union_tag_invalid" and err["ctx"]["expected_tags"] == "'a', 'b'"
    (err,) = errors({"name": "b", "size": 1, "part": {"n": 1}})
    assert err["type"] == "union_tag_not_found"
    (err,) = errors({"name": "b", "size": 1, "part": {"kind": ["a"]}})
    assert err["type"] == "union_tag_invalid"  # an unhashable tag is not a crash


def test_section_checks_run_once_the_fields_are_valid() -> None:
    (err,) = errors({"name": "forbidden", "size": 1})
    assert err["loc"] == () and err["msg"] == "Value error, that name is taken"
    # a field error first: the section's own check does not run on invalid fields
    assert kinds({"name": "forbidden", "size": 0}) == [("greater_than", ("size",))]


def test_a_section_is_frozen_and_copies_share_nothing_mutable() -> None:
    a, b = Box(name="b", size=1), Box(name="b", size=1)
    assert a == b and hash(a.point) == hash(b.point) and a.items is not b.items
    with pytest.raises(TypeError, match="frozen"):
        a.size = 2.0  # type: ignore[misc]
    c = a.replace(update={"size": 3.0})
    assert c.size == 3.0 and a.size == 1.0 and "size" in c.fields_given
    with pytest.raises(ValueError, match="no field"):
        a.replace(update={"nope": 1})
    with pytest.raises(SchemaError):
        Box(name="b")


def test_dump_pickle_and_deepcopy_round_trip_a_real_config() -> None:
    path = ROOT / "configs" / "robot" / "panda_torque_circle.yaml"
    cfg = parse_config(read_yaml_file(path), path.parent, path.name)
    data = cfg.resolved()
    assert isinstance(data["robot"]["gravity"], list)  # json mode: tuples as lists
    assert isinstance(cfg.as_dict()["robot"]["gravity"], tuple)
    again = Config.validate(data)
    assert again == cfg and again.resolved() == data
    assert pickle.loads(pickle.dumps(cfg)) == cfg and copy.deepcopy(cfg) == cfg


def test_model_fields_report_the_annotation_and_default() -> None:
    fields = Box.section_fields
    assert list(fields)[:3] == ["name", "size", "count"]
    assert fields["name"].is_required() and not fields["count"].is_required()
    assert fields["count"].annotation is int and fields["count"].default == 2
