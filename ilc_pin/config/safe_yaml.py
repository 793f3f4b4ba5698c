"""Bounded, strict reading of YAML text into plain data (dicts, lists, str, int, float,
bool, None).

Safe loading only, and more: a key given twice in one mapping is an error naming both lines;
the work is bounded (file size, nesting depth, and the number of nodes after expanding
aliases, so an alias bomb or a recursive alias is refused instead of hanging); values YAML
cannot construct (`!!int 'abc'`), text that is not UTF-8, dates, binary data, non-string
keys and non-finite numbers are errors naming where they are. Numbers written like `1e-3`
read as numbers (YAML 1.2), not as the string "1e-3" of YAML 1.1.

Every problem raises `YamlError(message)`; callers prefix it with the file's name.

With libyaml (PyYAML's C extension, `yaml.__with_libyaml__`) the text is scanned and
composed in C and only constructed in Python (`CStrictLoader`): the same rules, checked by
the same Python code, in a fraction of the time; without it, the pure-Python
`StrictLoader`. libyaml's composer is recursive C code, so the depth bound is checked
first, on a token scan of its own. `dump_yaml` writes plain data with the C emitter
likewise.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import yaml

MAX_BYTES = 10_000_000
MAX_DEPTH = 50
MAX_NODES = 200_000
MAX_INT = 2**63

_MERGE = "tag:yaml.org,2002:merge"
_OPEN = (yaml.FlowSequenceStartToken, yaml.FlowMappingStartToken,
         yaml.BlockSequenceStartToken, yaml.BlockMappingStartToken)
_CLOSE = (yaml.FlowSequenceEndToken, yaml.FlowMappingEndToken, yaml.BlockEndToken)


class YamlError(ValueError):
    """The text is not YAML a config can be read from; the message says where and why."""


class _Strict:
    """Refuses duplicate keys and names values it cannot construct (mixed into a loader)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == _MERGE or not isinstance(key_node, yaml.ScalarNode):
                    continue
                key = self.construct_object(key_node)  # type: ignore[attr-defined]
                line = key_node.start_mark.line + 1
                try:
                    first = seen.get(key)
                    seen.setdefault(key, line)
                except TypeError:  # unhashable: SafeLoader says so below
                    continue
                if first is not None:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key '{_cut(key)}' in lines {first} and {line}; "
                        "a key may appear once in a mapping (the second would silently "
                        "replace the first): keep one", key_node.start_mark)
        return super().construct_mapping(node, deep)  # type: ignore[misc]

    def construct_object(self, node: yaml.Node, deep: bool = False) -> Any:
        try:
            return super().construct_object(node, deep)  # type: ignore[misc]
        except (ValueError, TypeError, OverflowError) as exc:  # e.g. !!int 'abc'
            raise yaml.constructor.ConstructorError(
                None, None, f"cannot read the value {_cut(node.value)!r} tagged {node.tag}: "
                f"{exc}", node.start_mark) from None


class StrictLoader(_Strict, yaml.SafeLoader):
    """SafeLoader that refuses duplicate keys and reads `1e-3` as a float."""

    yaml_implicit_resolvers = {k: list(v)
                               for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}


#: `1e-3` (no dot) is a float for the strict loaders, not a string as in YAML 1.1.
EXPONENT_FLOAT = re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$")
StrictLoader.add_implicit_resolver("tag:yaml.org,2002:float", EXPONENT_FLOAT,
                                   list("-+0123456789"))

CStrictLoader: type | None = None
if yaml.__with_libyaml__:
    class CStrictLoader(_Strict, yaml.CSafeLoader):  # type: ignore[no-redef]
        """StrictLoader on libyaml's scanner, parser and composer."""

        yaml_implicit_resolvers = {k: list(v)
                                   for k, v in StrictLoader.yaml_implicit_resolvers.items()}

_BaseDumper: type = yaml.CSafeDumper if yaml.__with_libyaml__ else yaml.SafeDumper


class StrictDumper(_BaseDumper):  # type: ignore[misc, valid-type]
    """The dumper that knows the strict loaders' extra float form: a string such as
    '1e-4' is written quoted, so that it reads back as the string it was."""

    yaml_implicit_resolvers = {k: list(v)
                               for k, v in _BaseDumper.yaml_implicit_resolvers.items()}


StrictDumper.add_implicit_resolver("tag:yaml.org,2002:float", EXPONENT_FLOAT,
                                   list("-+0123456789"))

#: The fastest loader PyYAML has here, and the dumper alike.
LOADER: type = CStrictLoader or StrictLoader
DUMPER: type = StrictDumper


def dump_yaml(data: Any) -> str:
    """Plain data as block YAML, keys in their order, which yaml.safe_load reads back
    equal (libyaml's emitter, where PyYAML has it, may style a value differently from
    the pure-Python one, e.g. an empty key)."""
    return yaml.dump(data, Dumper=DUMPER, sort_keys=False)


def _cut(value: Any, limit: int = 60) -> str:
    text = str(value)
    return text if len(text) <= limit else text[:limit] + f"... ({len(text)} characters)"


def read_yaml_file(path: Path) -> Any:
    """The plain data of a YAML file; `YamlError` on any problem (size, encoding, syntax,
    duplicate keys, depth, alias expansion, value types)."""
    try:
        size = path.stat().st_size
        if size > MAX_BYTES:
            raise YamlError(f"the file is {size / 1e6:.1f} MB; a config is at most "
                            f"{MAX_BYTES / 1e6:.0f} MB (put large arrays in .npy files)")
        raw = path.read_bytes()
    except OSError as exc:
        raise YamlError(f"cannot read the file: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise YamlError(f"the file is not UTF-8 text (byte {exc.start} in line {line}); "
                        "save it as UTF-8") from None
    return read_yaml(text)


def read_yaml(text: str, loader: type | None = None) -> Any:
    """The plain data of YAML text (see the module docstring); `YamlError` on any problem.
    loader: StrictLoader or CStrictLoader (default: LOADER)."""
    if "\x00" in text:
        raise YamlError("the text contains a NUL character; it is not a YAML text file")
    loader = loader or LOADER
    try:
        try:
            _check_depth(text, loader)
        except UnicodeEncodeError:  # a lone surrogate: libyaml reads UTF-8 only
            loader = StrictLoader  # which names the character and where it is
            _check_depth(text, loader)
        reader = loader(text)
        try:
            node = reader.get_single_node()
            if node is None:
                return None
            _check_nodes(node)
            data = reader.construct_document(node)
        finally:
            reader.dispose()
    except yaml.YAMLError as exc:
        raise YamlError(f"not valid YAML: {exc}") from None
    except RecursionError:  # _check_depth bounds nesting; this is a second guard
        raise YamlError(f"nested too deeply (at most {MAX_DEPTH} levels)") from None
    check_plain(data)
    return data


def _check_depth(text: str, loader: type) -> None:
    """Bound nesting before anything recursive (the composer) sees the text."""
    scanner = loader(text)
    try:
        depth = 0
        while scanner.check_token():
            token = scanner.get_token()
            if isinstance(token, _OPEN):
                depth += 1
                if depth > MAX_DEPTH:
                    raise YamlError(f"nested more than {MAX_DEPTH} levels deep (line "
                                    f"{token.start_mark.line + 1}); a config is a few "
                                    "levels deep")
            elif isinstance(token, _CLOSE):
                depth -= 1
    finally:
        scanner.dispose()


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def _check_nodes(root: yaml.Node) -> None:
    """Refuse recursive aliases and documents of more than MAX_NODES nodes once aliases
    are expanded (an alias bomb), without expanding them."""
    size: dict[int, int] = {}
    open_: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        if done:
            open_.discard(id(node))
            size[id(node)] = n = 1 + sum(size[id(c)] for c in _children(node))
            if n > MAX_NODES:
                raise YamlError(f"the document expands to more than {MAX_NODES} values "
                                f"(aliases repeat what they name; line "
                                f"{node.start_mark.line + 1}); write a smaller config")
            continue
        if id(node) in size:
            continue
        if id(node) in open_:
            raise YamlError(f"an alias refers to a value that contains it (line "
                            f"{node.start_mark.line + 1}); a config cannot be recursive")
        open_.add(id(node))
        stack.append((node, True))
        stack.extend((c, False) for c in _children(node) if id(c) not in size)


def check_plain(data: Any, loc: tuple[Any, ...] = ()) -> None:
    """Only mappings with string keys, lists, strings, bools, None, integers of at most 63
    bits and finite floats; `YamlError` naming the path of anything else."""
    stack: list[tuple[Any, tuple[Any, ...]]] = [(data, loc)]
    while stack:
        value, where = stack.pop()
        if isinstance(value, dict):
            for k, v in value.items():
                if not isinstance(k, str):
                    raise YamlError(f"'{format_loc(where)}': the key {_cut(repr(k))} is not "
                                    "a string; keys are names: quote it")
                stack.append((v, where + (k,)))
        elif isinstance(value, list):
            stack.extend((v, where + (i,)) for i, v in enumerate(value))
        elif isinstance(value, bool) or value is None or isinstance(value, str):
            continue
        elif isinstance(value, int):
            if abs(value) >= MAX_INT:
                raise YamlError(f"'{format_loc(where)}': the integer {_cut(value)} is too "
                                "large")
        elif isinstance(value, float):
            if not math.isfinite(value):
                raise YamlError(f"'{format_loc(where)}' must be a finite number, got {value}")
        else:
            raise YamlError(f"'{format_loc(where)}': a {type(value).__name__} "
                            f"({_cut(value)}) is not a config value; write a number or "
                            "quote it as a string")


def format_loc(loc: tuple[Any, ...]) -> str:
    """A path like `learning.updates[0].L` from ('learning', 'updates', 0, 'L')."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(top level)"
