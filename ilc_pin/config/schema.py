"""Strict validation of plain data (as read from YAML or JSON) into frozen, typed sections.

A config section is a class with annotated fields, like a dataclass:

    class TimeCfg(Section):
        dt: PositiveFloat
        T: PositiveFloat = 1.0

        @section_validator(mode="after")
        def _multiple(self) -> "TimeCfg": ...

`TimeCfg.validate(data)` checks `data` against the annotations and returns a frozen
instance, or raises `SchemaError` listing every problem with its location. The rules
are strict: booleans and strings are not numbers, a float is not an integer (an integer
is a float), a number is not a string, unknown keys are errors, numbers are finite. The
annotations understood: float, int, str, bool, Any, None, Literal, list, tuple (fixed or
`...`), dict, Optional / Union (the first member that validates), other sections, and
`Annotated` with `Field(gt, ge, lt, le, min_length, discriminator)`, `AfterValidator`
and `PlainValidator`.

Names: `Section.validate`, `Section.section_fields`, `replace` (a copy with changed fields),
`as_dict`, `fields_given`; `SchemaError.problems()` gives the records (`type`, `loc`, `msg`,
`input`, `ctx`). The names are this module's own: it is not pydantic and does not try to
behave like it beyond what the config needs.

Why a validator of our own: pydantic's import and the building of its validators for the
config's ~40 sections took about a third of `ilc-pin run`'s start-up (0.13 s). msgspec was
measured as the maintained alternative (`benchmarks/validator_choice.py`, fresh processes
against a bare interpreter): it adds 26 ms to import where this module adds 17 ms, and it
reports only the first error of a document with two, where a config's user wants every
problem at once. Here a section's type hints are resolved on its first validation,
and validation walks the hints directly (configs are small: well under a millisecond).
"""

from __future__ import annotations

import copy
import json
import math
import sys
import types
import typing
from typing import Annotated, Any, Callable, Literal, Union

_MISSING: Any = type("_Missing", (), {"__repr__": lambda self: "<required>"})()
_FAIL: Any = object()  # returned by a validator that recorded an error
_UNIONS = (Union, types.UnionType)


class Field:
    """Constraints of a field, inside `Annotated[...]`: bounds on a number (gt, ge, lt,
    le), a minimum length of a list or string, the key of a discriminated union."""

    __slots__ = ("gt", "ge", "lt", "le", "min_length", "discriminator")

    def __init__(self, *, gt: float | None = None, ge: float | None = None,
                 lt: float | None = None, le: float | None = None,
                 min_length: int | None = None, discriminator: str | None = None) -> None:
        self.gt, self.ge, self.lt, self.le = gt, ge, lt, le
        self.min_length, self.discriminator = min_length, discriminator


class AfterValidator:
    """`func(value) -> value`, run after the annotated type validated; a ValueError it
    raises becomes a validation error at the field."""

    __slots__ = ("func",)

    def __init__(self, func: Callable[[Any], Any]) -> None:
        self.func = func


class PlainValidator:
    """`func(raw value) -> value` instead of the annotated type's validation."""

    __slots__ = ("func",)

    def __init__(self, func: Callable[[Any], Any]) -> None:
        self.func = func


def section_validator(*, mode: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Mark a method `check(self) -> self` to run once every field is valid (mode "after",
    the only mode); a ValueError it raises is a validation error of the section."""
    if mode != "after":
        raise ValueError(f"section_validator supports mode='after' only, not {mode!r}")

    def mark(func: Callable[..., Any]) -> Callable[..., Any]:
        func.__schema_after__ = True  # type: ignore[attr-defined]
        return func

    return mark


PositiveFloat = Annotated[float, Field(gt=0.0)]
NonNegativeFloat = Annotated[float, Field(ge=0.0)]
PositiveInt = Annotated[int, Field(gt=0)]


class SchemaError(ValueError):
    """Every problem found in one validation; `problems()` lists them as records
    {type, loc, msg, input[, ctx]}, loc the path of keys and indices to the value."""

    def __init__(self, title: str, errors: list[dict[str, Any]]) -> None:
        self.title = title
        self._errors = errors
        lines = [f"{len(errors)} validation error{'s' if len(errors) != 1 else ''} for {title}"]
        for e in errors:
            lines.append(".".join(map(str, e["loc"])) or "(top level)")
            lines.append(f"  {e['msg']}")
        super().__init__("\n".join(lines))

    def problems(self) -> list[dict[str, Any]]:
        return [dict(e) for e in self._errors]


class FieldInfo:
    """A field of a section: annotation (its type, outer `Annotated` removed, as pydantic's
    FieldInfo.annotation), default (`_MISSING` if required), hint (the full annotation)."""

    __slots__ = ("annotation", "default", "hint")

    def __init__(self, annotation: Any, default: Any, hint: Any) -> None:
        self.annotation, self.default, self.hint = annotation, default, hint

    def is_required(self) -> bool:
        return self.default is _MISSING

    def __repr__(self) -> str:
        return f"FieldInfo(annotation={self.annotation!r}, default={self.default!r})"


class _SectionType(type):
    """The metaclass: `section_fields` is computed on first use (type hints resolved then,
    so forward references to sections defined later in the module work)."""

    @property
    def section_fields(cls) -> dict[str, FieldInfo]:
        fields = cls.__dict__.get("_schema_fields")
        if fields is None:
            fields = _collect_fields(cls)
            cls._schema_fields = fields
        return fields


def _collect_fields(cls: type) -> dict[str, FieldInfo]:
    fields: dict[str, FieldInfo] = {}
    for klass in reversed(cls.__mro__):
        raw = klass.__dict__.get("__annotations__", {})
        module = sys.modules.get(klass.__module__)
        namespace = dict(vars(module)) if module is not None else {}
        for name, ann in raw.items():
            if name.startswith("_"):
                continue
            hint = _resolve_inside(ann, namespace | {klass.__name__: klass})
            if typing.get_origin(hint) is typing.ClassVar:
                continue
            default = klass.__dict__.get(name, fields[name].default if name in fields
                                         else _MISSING)
            outer = typing.get_args(hint)[0] if typing.get_origin(hint) is Annotated else hint
            fields[name] = FieldInfo(outer, default, hint)
    return fields


def _resolve(text: str, namespace: dict[str, Any]) -> Any:
    """An annotation written as text (`from __future__ import annotations`) as a type, with
    the names inside it (`list["ParameterCfg"]`) resolved too."""
    try:
        hint = eval(text, namespace)  # noqa: S307 (annotations of this package's own classes)
    except Exception as exc:
        raise TypeError(f"cannot resolve the annotation {text!r}: {exc}") from exc
    return _resolve_inside(hint, namespace)


def _resolve_inside(hint: Any, namespace: dict[str, Any]) -> Any:
    if isinstance(hint, str):
        return _resolve(hint, namespace)
    if isinstance(hint, typing.ForwardRef):
        return _resolve(hint.__forward_arg__, namespace)
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is None or origin is Literal or not args:
        return hint
    if origin is Annotated:
        return Annotated[(_resolve_inside(args[0], namespace), *hint.__metadata__)]
    inner = tuple(a if a is Ellipsis else _resolve_inside(a, namespace) for a in args)
    if inner == args:
        return hint
    if origin in _UNIONS:
        return Union[inner]
    return types.GenericAlias(origin, inner)


def _after_validators(cls: type) -> list[Callable[[Any], Any]]:
    found = cls.__dict__.get("_schema_after")
    if found is None:
        found, seen = [], set()
        for klass in cls.__mro__:
            for name, value in klass.__dict__.items():
                if name not in seen and getattr(value, "__schema_after__", False):
                    found.append(value)
                seen.add(name)
        found.reverse()  # base classes' checks first
        cls._schema_after = found
    return found


class Section(metaclass=_SectionType):
    """Base of a validated, frozen section. Unknown keys are errors."""

    section_fields: typing.ClassVar[dict[str, FieldInfo]]

    def __init__(self, **data: Any) -> None:
        errors: list[dict[str, Any]] = []
        done = _validate_section(type(self), data, (), errors, into=self)
        if done is _FAIL:
            raise SchemaError(type(self).__name__, errors)

    # ---- pydantic-style API ------------------------------------------------------------
    @classmethod
    def validate(cls, data: Any, *, strict: bool = True) -> Any:
        """A validated instance of this section from plain data (always strict)."""
        errors: list[dict[str, Any]] = []
        out = _validate_section(cls, data, (), errors)
        if out is _FAIL:
            raise SchemaError(cls.__name__, errors)
        return out

    @classmethod
    def validate_json(cls, text: str | bytes, *, strict: bool = True) -> Any:
        """`validate` of JSON text."""
        return cls.validate(json.loads(text))

    @property
    def fields_given(self) -> set[str]:
        """The fields given in the data (not filled in from their defaults)."""
        return set(self.__dict__["__fields_set__"])

    def replace(self, *, update: dict[str, Any] | None = None, deep: bool = False) -> Any:
        """A copy with the fields in `update` replaced (not validated, as pydantic's)."""
        new = object.__new__(type(self))
        state = copy.deepcopy(self.__dict__) if deep else dict(self.__dict__)
        if update:
            unknown = set(update) - set(type(self).section_fields)
            if unknown:
                raise ValueError(f"{type(self).__name__} has no field(s) {sorted(unknown)}")
            state.update(update)
            state["__fields_set__"] = frozenset(state["__fields_set__"] | set(update))
        new.__dict__.update(state)
        return new

    def as_dict(self, *, mode: str = "python") -> dict[str, Any]:
        """Plain data of every field; mode "json": tuples as lists too."""
        return {name: _dump(getattr(self, name), mode == "json")
                for name in type(self).section_fields}

    # ---- value semantics ---------------------------------------------------------------
    def _values(self) -> tuple[Any, ...]:
        return tuple(self.__dict__[name] for name in type(self).section_fields)

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return self._values() == other._values()  # type: ignore[attr-defined]

    def __hash__(self) -> int:
        return hash((type(self), self._values()))

    def __repr__(self) -> str:
        body = ", ".join(f"{name}={self.__dict__[name]!r}" for name in type(self).section_fields)
        return f"{type(self).__name__}({body})"

    def __setattr__(self, name: str, value: Any) -> None:
        raise TypeError(f"{type(self).__name__} is frozen: make a changed copy with "
                        f"replace(update={{{name!r}: ...}})")

    def __delattr__(self, name: str) -> None:
        raise TypeError(f"{type(self).__name__} is frozen")


def _dump(value: Any, as_json: bool) -> Any:
    if isinstance(value, Section):
        return value.as_dict(mode="json" if as_json else "python")
    if isinstance(value, list):
        return [_dump(v, as_json) for v in value]
    if isinstance(value, tuple):
        items = [_dump(v, as_json) for v in value]
        return items if as_json else tuple(items)
    if isinstance(value, dict):
        return {k: _dump(v, as_json) for k, v in value.items()}
    return value


# ---- validation ----------------------------------------------------------------------

def _error(errors: list[dict[str, Any]], kind: str, loc: tuple[Any, ...], msg: str,
           value: Any, ctx: dict[str, Any] | None = None) -> Any:
    record: dict[str, Any] = {"type": kind, "loc": loc, "msg": msg, "input": value}
    if ctx is not None:
        record["ctx"] = ctx
    errors.append(record)
    return _FAIL


def _number_text(x: float) -> str:
    return str(int(x)) if isinstance(x, float) and x.is_integer() and abs(x) < 1e15 else str(x)


def _choices_text(choices: tuple[Any, ...]) -> str:
    shown = [repr(c) for c in choices]
    return shown[0] if len(shown) == 1 else f"{', '.join(shown[:-1])} or {shown[-1]}"


def _label(tp: Any) -> str:
    """A union member's name in an error location (never a field name)."""
    origin = typing.get_origin(tp)
    if origin is Literal:
        return f"literal[{','.join(map(repr, typing.get_args(tp)))}]"
    if origin is Annotated:
        inner = typing.get_args(tp)[0]
        return f"constrained-{_label(inner)}" if isinstance(inner, type) else _label(inner)
    if origin is not None:
        args = ",".join(_label(a) for a in typing.get_args(tp))
        return f"{getattr(origin, '__name__', str(origin)).lower()}[{args}]"
    return getattr(tp, "__name__", str(tp))


def _validate(tp: Any, value: Any, loc: tuple[Any, ...], errors: list[dict[str, Any]],
              discriminator: str | None = None) -> Any:
    """value checked against type tp; _FAIL (with errors appended) if it does not fit."""
    if tp is Any:
        return value
    if isinstance(tp, type) and issubclass(tp, Section):
        return _validate_section(tp, value, loc, errors)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return _error(errors, "float_type", loc, "Input should be a valid number", value)
        out = float(value)
        if not math.isfinite(out):
            return _error(errors, "finite_number", loc, "Input should be a finite number", value)
        return out
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            return _error(errors, "int_type", loc, "Input should be a valid integer", value)
        return value
    if tp is str:
        if not isinstance(value, str):
            return _error(errors, "string_type", loc, "Input should be a valid string", value)
        return value
    if tp is bool:
        if not isinstance(value, bool):
            return _error(errors, "bool_type", loc, "Input should be a valid boolean", value)
        return value
    if tp is type(None) or tp is None:
        if value is not None:
            return _error(errors, "none_required", loc, "Input should be None", value)
        return None
    origin = typing.get_origin(tp)
    if origin is Annotated:
        return _validate_annotated(tp, value, loc, errors)
    if origin in _UNIONS:
        return _validate_union(typing.get_args(tp), value, loc, errors, discriminator)
    if origin is Literal:
        return _validate_literal(typing.get_args(tp), value, loc, errors)
    if origin is list:
        (item,) = typing.get_args(tp) or (Any,)
        if not isinstance(value, (list, tuple)):
            return _error(errors, "list_type", loc, "Input should be a valid array", value)
        out = [_validate(item, v, loc + (i,), errors) for i, v in enumerate(value)]
        return _FAIL if any(v is _FAIL for v in out) else out
    if origin is tuple:
        return _validate_tuple(typing.get_args(tp), value, loc, errors)
    if origin is dict:
        key_t, value_t = typing.get_args(tp) or (Any, Any)
        if not isinstance(value, dict):
            return _error(errors, "dict_type", loc, "Input should be an object", value)
        out_d: dict[Any, Any] = {}
        failed = False
        for k, v in value.items():
            key = _validate(key_t, k, loc + (k, "[key]"), errors)
            val = _validate(value_t, v, loc + (k,), errors)
            failed = failed or key is _FAIL or val is _FAIL
            out_d[key if key is not _FAIL else k] = val
        return _FAIL if failed else out_d
    raise TypeError(f"schema: unsupported annotation {tp!r} at {loc}")


def _validate_annotated(tp: Any, value: Any, loc: tuple[Any, ...],
                        errors: list[dict[str, Any]]) -> Any:
    inner, *meta = typing.get_args(tp)
    plain = next((m for m in meta if isinstance(m, PlainValidator)), None)
    if plain is not None:
        return _call(plain.func, value, loc, errors)
    fields = [m for m in meta if isinstance(m, Field)]
    discriminator = next((f.discriminator for f in fields if f.discriminator), None)
    out = _validate(inner, value, loc, errors, discriminator)
    if out is _FAIL:
        return _FAIL
    for f in fields:
        for key, bound, kind, words in (
                ("gt", f.gt, "greater_than", "greater than"),
                ("ge", f.ge, "greater_than_equal", "greater than or equal to"),
                ("lt", f.lt, "less_than", "less than"),
                ("le", f.le, "less_than_equal", "less than or equal to")):
            if bound is not None and not _BOUNDS[key](out, bound):
                return _error(errors, kind, loc, f"Input should be {words} {_number_text(bound)}",
                              value, {key: bound})
        if f.min_length is not None and len(out) < f.min_length:
            kind_name = "List" if isinstance(out, list) else "Value"
            return _error(errors, "too_short", loc,
                          f"{kind_name} should have at least {f.min_length} item"
                          f"{'s' if f.min_length != 1 else ''} after validation, not {len(out)}",
                          value, {"field_type": kind_name, "min_length": f.min_length,
                                  "actual_length": len(out)})
    for m in meta:
        if isinstance(m, AfterValidator):
            out = _call(m.func, out, loc, errors)
            if out is _FAIL:
                return _FAIL
    return out


_BOUNDS: dict[str, Callable[[Any, Any], bool]] = {
    "gt": lambda x, b: x > b, "ge": lambda x, b: x >= b,
    "lt": lambda x, b: x < b, "le": lambda x, b: x <= b}


def _call(func: Callable[[Any], Any], value: Any, loc: tuple[Any, ...],
          errors: list[dict[str, Any]]) -> Any:
    try:
        return func(value)
    except ValueError as exc:
        return _error(errors, "value_error", loc, f"Value error, {exc}", value, {"error": exc})


def _validate_union(members: tuple[Any, ...], value: Any, loc: tuple[Any, ...],
                    errors: list[dict[str, Any]], discriminator: str | None) -> Any:
    options = [m for m in members if m is not type(None)]
    if len(options) < len(members) and value is None:
        return None
    if discriminator is not None:
        return _validate_tagged(options, value, loc, errors, discriminator)
    if len(options) == 1:
        return _validate(options[0], value, loc, errors)
    tried: list[dict[str, Any]] = []
    for member in options:
        attempt: list[dict[str, Any]] = []
        out = _validate(member, value, loc + (_label(member),), attempt)
        if out is not _FAIL:
            return out
        tried += attempt
    errors += tried
    return _FAIL


def _tags(member: Any, key: str) -> tuple[Any, ...]:
    info = member.section_fields.get(key) if isinstance(member, type) else None
    return typing.get_args(info.annotation) if info is not None else ()


def _validate_tagged(options: list[Any], value: Any, loc: tuple[Any, ...],
                     errors: list[dict[str, Any]], key: str) -> Any:
    """A discriminated union: the member whose `key` field has the value's tag."""
    if not isinstance(value, dict):
        return _error(errors, "model_attributes_type", loc,
                      "Input should be a valid dictionary or object to extract fields from",
                      value)
    expected = ", ".join(repr(t) for m in options for t in _tags(m, key))
    if key not in value:
        return _error(errors, "union_tag_not_found", loc,
                      f"Unable to extract tag using discriminator '{key}'", value,
                      {"discriminator": f"'{key}'"})
    tag = value[key]
    for member in options:
        try:
            hit = tag in _tags(member, key)
        except TypeError:  # an unhashable tag (a list, a mapping): no member has it
            hit = False
        if hit:
            return _validate(member, value, loc + (tag,), errors)
    return _error(errors, "union_tag_invalid", loc,
                  f"Input tag '{tag}' found using '{key}' does not match any of the expected "
                  f"tags: {expected}", value,
                  {"discriminator": f"'{key}'", "tag": str(tag), "expected_tags": expected})


def _validate_literal(choices: tuple[Any, ...], value: Any, loc: tuple[Any, ...],
                      errors: list[dict[str, Any]]) -> Any:
    for c in choices:
        # like pydantic, True matches the choice 1 (config.py's parse_config refuses it)
        same_kind = type(value) is type(c) or (isinstance(value, bool) and type(c) is int)
        if same_kind and value == c:
            return c
    text = _choices_text(choices)
    return _error(errors, "literal_error", loc, f"Input should be {text}", value,
                  {"expected": text})


def _validate_tuple(args: tuple[Any, ...], value: Any, loc: tuple[Any, ...],
                    errors: list[dict[str, Any]]) -> Any:
    if not isinstance(value, (list, tuple)):
        return _error(errors, "tuple_type", loc, "Input should be a valid array", value)
    if len(args) == 2 and args[1] is Ellipsis:
        out = [_validate(args[0], v, loc + (i,), errors) for i, v in enumerate(value)]
        return _FAIL if any(v is _FAIL for v in out) else tuple(out)
    if len(value) > len(args):
        return _error(errors, "too_long", loc, f"Tuple should have at most {len(args)} items "
                      f"after validation, not {len(value)}", value,
                      {"field_type": "Tuple", "max_length": len(args),
                       "actual_length": len(value)})
    out = [_validate(t, v, loc + (i,), errors) for i, (t, v) in enumerate(zip(args, value))]
    for i in range(len(value), len(args)):
        out.append(_error(errors, "missing", loc + (i,), "Field required", value))
    return _FAIL if any(v is _FAIL for v in out) else tuple(out)


def _validate_section(cls: Any, value: Any, loc: tuple[Any, ...],
                      errors: list[dict[str, Any]], into: Any = None) -> Any:
    if isinstance(value, cls) and into is None:
        return value
    if not isinstance(value, dict):
        return _error(errors, "model_type", loc, "Input should be an object", value,
                      {"class_name": cls.__name__})
    fields = cls.section_fields
    before = len(errors)
    state: dict[str, Any] = {}
    for name, info in fields.items():
        if name in value:
            state[name] = _validate(info.hint, value[name], loc + (name,), errors)
        elif info.default is _MISSING:
            _error(errors, "missing", loc + (name,), "Field required", value)
        else:
            d = info.default
            state[name] = copy.deepcopy(d) if isinstance(d, (list, dict, set)) else d
    for key in value:
        if key not in fields:
            _error(errors, "extra_forbidden", loc + (key,), "Extra inputs are not permitted",
                   value[key])
    if len(errors) > before:
        return _FAIL
    obj = object.__new__(cls) if into is None else into
    obj.__dict__.update(state)
    obj.__dict__["__fields_set__"] = frozenset(k for k in value if k in fields)
    for check in _after_validators(cls):
        try:
            result = check(obj)
        except ValueError as exc:
            return _error(errors, "value_error", loc, f"Value error, {exc}", value,
                          {"error": exc})
        obj = obj if result is None else result
    return obj
