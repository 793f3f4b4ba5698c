"""Overrides: set one config value by its path, `feedback.Kp=[400, 400]` or
`learning.updates[0].R=1e-6` (`ilc-pin run --set`, and every sweep member).

A path is walked along the config schema (the sections of `config.py`) and the
YAML data at the same time, so a misspelt part is named together with what exists there
before anything runs. The value is YAML (read like config files, `safe_yaml.py`: `1e-6`
is a number) and the whole config is then validated as if it had been written in the file.
"""

from __future__ import annotations

import copy
import difflib
import re
import types
import typing
from typing import Annotated, Any, Iterable, Union

import yaml

from ilc_pin.config.schema import Section
from ilc_pin.errors import ConfigError, cut

Part = Union[str, int]

_PATH = re.compile(r"^[A-Za-z_]\w*(\[\d+\])*(\.[A-Za-z_]\w*(\[\d+\])*)*$")
_PART = re.compile(r"([A-Za-z_]\w*)|\[(\d+)\]")
_UNIONS = (Union, types.UnionType)
_TAGS = ("type", "law")  # discriminator keys of the config's tagged unions


def parse_value(text: str) -> Any:
    """A value as YAML: `[400, 400]`, `1e-6`, `{law: 2, ...}`, `null` (`safe_yaml`)."""
    from ilc_pin.config.safe_yaml import YamlError, read_yaml

    try:
        return read_yaml(text)
    except YamlError as exc:
        why = cut(" ".join(str(exc).split()), 240)
        raise ConfigError(f"value '{cut(text)}': {why}") from None


def parse_path(path: str) -> list[Part]:
    """`learning.updates[0].R` -> ['learning', 'updates', 0, 'R']."""
    if not _PATH.match(path):
        raise ConfigError(f"'{cut(path)}' is not a config path; write keys separated by dots "
                          "and list indices in brackets, e.g. learning.updates[0].R")
    return [name if name else int(index) for name, index in _PART.findall(path)]


def format_path(parts: Iterable[Part]) -> str:
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out or "(top level)"


def format_value(value: Any) -> str:
    """A value as one line of YAML that `parse_value` reads back to the same value."""
    text = yaml.safe_dump(value, default_flow_style=True, width=10**6)
    return text.removesuffix("\n").removesuffix("\n...").strip()


def parse_override(text: str) -> tuple[str, Any]:
    """`PATH=VALUE` -> (path, value)."""
    path, sep, value = text.partition("=")
    if not sep or not path.strip():
        raise ConfigError(f"--set '{cut(text)}': expected PATH=VALUE, e.g. "
                          "feedback.Kp=[400, 400]")
    parse_path(path.strip())
    return path.strip(), parse_value(value)


def set_path(data: dict[str, Any], path: str, value: Any, schema: type[Section]) -> None:
    """Set `path` in the config data (in place), checking every part against `schema`."""
    parts = parse_path(path)
    node, annotation = data, schema
    for i, part in enumerate(parts):
        annotation = _child(annotation, part, node, parts[:i], path)
        if i == len(parts) - 1:
            node[part] = copy.deepcopy(value)
        else:
            node = _descend(node, part, parts[:i + 1], parts[i + 1], path)


def apply_overrides(data: dict[str, Any], overrides: Iterable[tuple[str, Any]],
                    schema: type[Section]) -> dict[str, Any]:
    """A copy of `data` with each (path, value) set, in order."""
    out = copy.deepcopy(data)
    for path, value in overrides:
        set_path(out, path, value, schema)
    return out


# ---- walking the schema ------------------------------------------------------------

def _strip(annotation: Any) -> Any:
    while typing.get_origin(annotation) is Annotated:
        annotation = typing.get_args(annotation)[0]
    return annotation


def _members(annotation: Any) -> list[Any]:
    annotation = _strip(annotation)
    if typing.get_origin(annotation) in _UNIONS:
        return [m for a in typing.get_args(annotation) for m in _members(a)
                if m is not type(None)]
    return [annotation]


def _is_model(t: Any) -> bool:
    return isinstance(t, type) and issubclass(t, Section)


def _pick_model(models: list[type[Section]], node: Any) -> type[Section] | None:
    """The member of a tagged union that the data's `type` / `law` selects."""
    if len(models) == 1:
        return models[0]
    for model in models:
        for tag in _TAGS:
            if tag in model.section_fields and isinstance(node, dict) and node.get(tag) in \
                    typing.get_args(_strip(model.section_fields[tag].annotation)):
                return model
    return None


def _child(annotation: Any, part: Part, node: Any, where: list[Part], path: str) -> Any:
    """The annotation of `part` inside a value of type `annotation` (data `node`)."""
    members = _members(annotation)
    here = format_path(where)
    if isinstance(part, str):
        models = [m for m in members if _is_model(m)]
        model = _pick_model(models, node)
        if model is not None:
            if part not in model.section_fields:
                raise _unknown(path, part, here, list(model.section_fields))
            return model.section_fields[part].annotation
        if models:
            tags = sorted({t for m in models for t in _TAGS if t in m.section_fields})
            raise ConfigError(f"'{cut(path)}': set '{cut(here)}.{tags[0]}' first (it decides "
                              f"which keys '{cut(here)}' has)")
        for m in members:
            if typing.get_origin(m) is dict:
                return typing.get_args(m)[1]
        raise ConfigError(f"'{cut(path)}': '{cut(here)}' is a single value; it has no key "
                          f"'{cut(part)}'")
    for m in members:
        origin = typing.get_origin(m)
        if origin in (list, tuple) or m is Any:
            args = typing.get_args(m)
            _check_index(node, part, here, path)
            return args[0] if args else Any
    raise ConfigError(f"'{cut(path)}': '{cut(here)}' is not a list; it has no index [{part}]")


def _check_index(node: Any, index: int, here: str, path: str) -> None:
    size = len(node) if isinstance(node, list) else 0
    if index >= size:
        has = ("no entries" if not size else "1 entry (index 0)" if size == 1
           else f"{size} entries (indices 0 to {size - 1})")
        raise ConfigError(f"'{cut(path)}': index [{index}] is out of range: '{cut(here)}' "
                          f"has {has}")


def _descend(node: Any, part: Part, where: list[Part], nxt: Part, path: str) -> Any:
    """The container at `part`, created (as a mapping) when the file leaves it out."""
    child = node[part] if isinstance(node, list) else node.get(part)
    if child is None:
        if isinstance(nxt, int):
            _check_index(None, nxt, format_path(where), path)
        child = node[part] = {}
    if isinstance(nxt, int) and not isinstance(child, list):
        raise ConfigError(f"'{cut(path)}': '{cut(format_path(where))}' is not a list; it has no "
                          f"index [{nxt}]")
    if isinstance(nxt, str) and not isinstance(child, dict):
        raise ConfigError(f"'{cut(path)}': '{cut(format_path(where))}' is "
                          f"{cut(repr(child))}, not a mapping; it has no key '{nxt}'")
    return child


def _unknown(path: str, part: str, here: str, keys: list[str]) -> ConfigError:
    close = difflib.get_close_matches(part, keys, n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    where = f"in '{cut(here)}'" if here != "(top level)" else "at the top level"
    return ConfigError(f"'{cut(path)}': unknown key '{cut(part)}' {where}{hint}; the keys "
                       f"there are: {', '.join(keys)}")
