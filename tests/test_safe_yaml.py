"""safe_yaml.py: the libyaml loader keeps every rule of the pure-Python one, and without
libyaml the pure-Python loader and dumper are used."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import PAPER, ROOT
from text_edits import edited_text
from ilc_pin.store import results
from ilc_pin.config import safe_yaml
from ilc_pin.config.safe_yaml import (MAX_DEPTH, CStrictLoader, StrictLoader, YamlError, dump_yaml,
                                      read_yaml, read_yaml_file)

SHIPPED = sorted(PAPER.glob("**/*.yaml")) + sorted(PAPER.parent.glob("*.yaml"))
LOADERS = [StrictLoader] + ([CStrictLoader] if CStrictLoader is not None else [])


def error(text: str, loader: type) -> str:
    with pytest.raises(YamlError) as info:
        read_yaml(text, loader)
    return str(info.value)


def test_libyaml_is_used_when_pyyaml_has_it() -> None:
    assert yaml.__with_libyaml__, "this machine's PyYAML has libyaml; the C path is tested"
    assert safe_yaml.LOADER is CStrictLoader and safe_yaml.DUMPER.__mro__[1] is yaml.CSafeDumper


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_both_loaders_read_every_shipped_config_alike(path: Path) -> None:
    text = path.read_text()
    assert read_yaml(text, CStrictLoader) == read_yaml(text, StrictLoader)


@pytest.mark.parametrize("loader", LOADERS, ids=lambda c: c.__name__)
def test_1e_minus_3_is_a_float_and_quoted_it_is_a_string(loader) -> None:
    assert read_yaml("a: 1e-3\nb: '1e-3'\nc: -2E+4\n", loader) == {
        "a": 1e-3, "b": "1e-3", "c": -2e4}


@pytest.mark.parametrize("loader", LOADERS, ids=lambda c: c.__name__)
@pytest.mark.parametrize("text, lines", [("a: 1\nb: 2\na: 3\n", (1, 3)),
                                         ("t: {dt: 1,\n  T: 2,\n  dt: 3}\n", (1, 3))])
def test_a_duplicate_key_names_both_lines(loader, text, lines) -> None:
    msg = error(text, loader)
    assert "duplicate key" in msg and f"lines {lines[0]} and {lines[1]}" in msg


@pytest.mark.parametrize("loader", LOADERS, ids=lambda c: c.__name__)
@pytest.mark.parametrize("text", [
    "x: " + "[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1) + "\n",
    "".join(" " * i + "a:\n" for i in range(MAX_DEPTH + 1)) + " " * (MAX_DEPTH + 1) + "1\n",
    "x: " + "{a: " * 5000 + "1" + "}" * 5000 + "\n",
])
def test_nesting_is_bounded_before_composing(loader, text) -> None:
    assert f"nested more than {MAX_DEPTH} levels deep" in error(text, loader)


@pytest.mark.parametrize("loader", LOADERS, ids=lambda c: c.__name__)
def test_nesting_up_to_the_bound_reads(loader) -> None:
    depth = MAX_DEPTH - 1  # the top-level mapping is one level
    assert read_yaml("x: " + "[" * depth + "]" * depth + "\n", loader) == {
        "x": eval("[" * depth + "]" * depth)}


@pytest.mark.parametrize("loader", LOADERS, ids=lambda c: c.__name__)
@pytest.mark.parametrize("text, says", [
    ("a: &a [*a]\n", "a config cannot be recursive"),
    ("a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
        f"a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * 10) + "]\n" for k in range(1, 7)),
     "expands to more than"),
    ("x: !!int 'abc'\n", "cannot read the value 'abc'"),
    ("a: 1\nb: [1, 2\nc: 3\n", "line "),
    ("a: b\n  c: d\n", "line 2"),
    ("a: *nothing\n", "undefined alias"),
    ("a: \x01\n", "not allowed"),
    ("when: 2024-01-01\n", "date"),
    ("x: .inf\n", "finite"),
])
def test_bad_yaml_is_a_yaml_error_saying_what_and_where(loader, text, says) -> None:
    assert says in error(text, loader)


@pytest.mark.parametrize("loader", LOADERS, ids=lambda c: c.__name__)
def test_a_lone_surrogate_is_named_with_its_position(loader) -> None:
    msg = error("a: caf\udce9\n", loader)  # e.g. a --set value from undecodable argv bytes
    assert "#xdce9" in msg and "position 6" in msg


def test_a_file_that_is_not_utf8_or_holds_nul_is_refused(tmp_path: Path) -> None:
    bad = tmp_path / "c.yaml"
    bad.write_bytes(b"name: x\nother: caf\xe9\n")
    with pytest.raises(YamlError, match="not UTF-8 text .* line 2"):
        read_yaml_file(bad)
    bad.write_bytes(b"name: x\x00\n")
    with pytest.raises(YamlError, match="NUL"):
        read_yaml_file(bad)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_dump_yaml_of_a_shipped_config_reads_back_equal(path: Path) -> None:
    data = read_yaml_file(path)
    assert read_yaml(dump_yaml(data)) == data


PLAIN = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-2**63 + 1, 2**63 - 1),
              st.floats(allow_nan=False, allow_infinity=False), st.text(max_size=90)),
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(st.text(max_size=8), inner, max_size=4)),
    max_leaves=16)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(data=st.dictionaries(st.text(max_size=8), PLAIN, max_size=5))
def test_config_yaml_written_by_either_emitter_reads_back_equal_with_either_loader(data
                                                                                   ) -> None:
    """A result folder's config.yaml: written now (dump_yaml) or before (yaml.safe_dump),
    read by results.read_config's loader or the pure-Python one."""
    for text in (dump_yaml(data), yaml.safe_dump(data, sort_keys=False)):
        assert yaml.load(text, Loader=results.SAFE_LOADER) == data
        assert yaml.load(text, Loader=yaml.SafeLoader) == data


WITHOUT_LIBYAML = """
import sys
sys.modules["yaml._yaml"] = None  # as if PyYAML were built without libyaml
import yaml
assert not yaml.__with_libyaml__
from ilc_pin.config import safe_yaml
from ilc_pin.store import results
from ilc_pin.config.sections import load_config
assert safe_yaml.CStrictLoader is None and safe_yaml.LOADER is safe_yaml.StrictLoader
assert safe_yaml.DUMPER.__mro__[1] is yaml.SafeDumper and results.SAFE_LOADER is yaml.SafeLoader
assert safe_yaml.read_yaml("a: 1e-3") == {"a": 1e-3}
try:
    safe_yaml.read_yaml("a: 1\\na: 2\\n")
except safe_yaml.YamlError as exc:
    assert "lines 1 and 2" in str(exc), exc
else:
    raise AssertionError("duplicate key read")
cfg = load_config(sys.argv[1])
assert safe_yaml.read_yaml(safe_yaml.dump_yaml(cfg.resolved())) == cfg.resolved()
print("ok")
"""


def test_without_libyaml_the_pure_python_loader_and_dumper_are_used() -> None:
    proc = subprocess.run([sys.executable, "-c", WITHOUT_LIBYAML,
                           str(PAPER / "ex1b_law2b.yaml")], capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr


EDITS = st.lists(st.tuples(st.sampled_from(["insert", "delete", "duplicate", "indent"]),
                           st.floats(0, 1), st.sampled_from(
                               ["", ":", "- ", "[", "]", "{", "}", "&a ", "*a", "!!int ", "'",
                                '"', "\t", "? ", "\n", "---\n", "<<: *a\n", "1e-3", "|\n",
                                "#", "~", "!!str "])), min_size=1, max_size=4)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(source=st.sampled_from(SHIPPED), edits=EDITS)
def test_where_both_loaders_read_a_mutated_config_they_read_the_same_data(source, edits
                                                                          ) -> None:
    """libyaml accepts a few texts the pure-Python scanner refuses (a tab inside a plain
    scalar: the config's own validation then names the key); never other data."""
    text = edited_text(source, edits)
    read = []
    for loader in LOADERS:
        try:
            read.append(read_yaml(text, loader))
        except YamlError:
            read.append(YamlError)
    if YamlError not in read:
        assert read[0] == read[-1]


@pytest.mark.parametrize("text", ["1e-4", "1E5", "-2.5e+3", "+1e0", "3e10"])
def test_a_string_the_strict_loader_reads_as_a_float_is_written_quoted(text) -> None:
    data = {"program": ["--noise", text], "value": float(text)}
    written = dump_yaml(data)
    assert read_yaml(written) == data  # the string stays a string, the float a float
    assert f"'{text}'" in written
