"""Fuzzing sweeps: any mutation of a shipped sweep file (its data, its YAML text, its
`derived` expressions, its sizes) loads and makes its members, or raises `IlcError`; any
damage to a finished sweep folder makes a re-run raise `IlcError` or finish with every
member done from an intact folder or failed with its error. Never another exception, a
hang (time limits) or unbounded memory (tracemalloc peaks), never a change outside the
sweep folder."""

from __future__ import annotations

import csv
import itertools
import json
import os
import shutil
import tempfile
import tracemalloc
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import PAPER, ROOT
from test_fuzz_config import FUZZ, EXAMPLES, container, paths, text_edits, time_limit, values
from text_edits import edited_text
from ilc_pin.errors import IlcError
from ilc_pin.sweep import load_sweep, parse_sweep, run_sweep
from ilc_pin.sweep.backends import InlineBackend
from ilc_pin.sweep.integrity import damage
from ilc_pin.sweep.member import read_row

SWEEPS = sorted((ROOT / "configs/sweeps").glob("*.yaml"))
MEMORY = 300e6  # [bytes] traced peak allowed for loading a sweep and making 50 members


def shipped(path: Path) -> dict[str, Any]:
    """A shipped sweep file's data, its base made absolute (the fuzz writes elsewhere)."""
    data = yaml.safe_load(path.read_text())
    data["base"] = str((path.parent / data["base"]).resolve())
    return data


def loads_or_ilc_error(load) -> None:
    """load() and the first 50 members' configs: fine, or an IlcError with a message;
    within 30 s and MEMORY."""
    tracemalloc.start()
    try:
        with time_limit(30):
            try:
                sweep = load()
                for member in itertools.islice(sweep.members(), 50):
                    sweep.member_config(member)
            except IlcError as exc:
                assert str(exc).strip() and len(str(exc)) < 20_000
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < MEMORY, f"{peak / 1e6:.0f} MB"


sizes = st.sampled_from([0, 1, 3, -1, 10**4, 10**6, 10**9, 10**18, 2**63, 1.5, 1e9, "7"])
expressions = st.one_of(
    st.text(alphabet="Lv_or*+-/%@~()0123456789. e", max_size=60),
    st.builds(lambda op, n: op.join(["Lv"] * n), st.sampled_from(["+", "*", "**", "-", "/"]),
              st.sampled_from([1, 2, 50, 101, 300, 20_000])),
    st.builds(lambda n: "-" * n + "Lv", st.sampled_from([1, 99, 100, 10_000])),
    st.sampled_from(["9 ** 9 ** 9", "2 ** 10 ** 8", "Lv ** Lv ** Lv", "(-Lv) ** 0.5",
                     "Lv / (Lv - Lv)", "Lv % 0", "1e308 * 10", "10 ** 300 * 10 ** 300",
                     "__import__('os')", "Lv.real", "[Lv]", "Lv if 1 else 2", "\x00"]))
distributions = st.fixed_dictionaries({}, optional={
    k: st.lists(st.one_of(st.floats(), st.integers(), st.sampled_from([1e308, -1e308, 0])),
                max_size=3) for k in ("uniform", "loguniform", "normal", "integers")})


@st.composite
def mutated_sweeps(draw: st.DrawFn) -> dict[str, Any]:
    data = shipped(draw(st.sampled_from(SWEEPS)))
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["replace", "delete", "add", "size", "expression",
                                     "distribution", "duplicate", "copy_entry"]))
        params = data.get("parameters")
        where = [p for p in paths(data) if p[0] != "base"] or [("name",)]
        path = draw(st.sampled_from(where))
        if kind == "replace":
            container(data, path)[path[-1]] = draw(values)
        elif kind == "delete" and len(path) > 1:
            del container(data, path)[path[-1]]
        elif kind == "add" and isinstance(container(data, path), dict):
            container(data, path)[draw(st.sampled_from(["values", "range", "samples", "zip",
                                                        "random", "path", "labels",
                                                        "max_members", "xyz"]))] = draw(values)
        elif kind == "size" and isinstance(params, list) and params:
            entry = draw(st.sampled_from(params))
            if isinstance(entry, dict):
                key = draw(st.sampled_from(["samples", "range", "max_members"]))
                entry[key] = (draw(sizes) if key != "range" else {
                    "start": draw(st.floats()), "stop": draw(st.floats()), "num": draw(sizes)})
        elif kind == "expression":
            data.setdefault("derived", {})[draw(st.sampled_from(
                ["learning.updates[0].Lp", "stop.tolerance", "feedback.Kp"]))] = draw(
                expressions)
        elif kind == "distribution" and isinstance(params, list):
            params.append({"name": "r", "samples": draw(st.integers(1, 5)),
                           "random": {"stop.tolerance": draw(distributions)}})
        elif kind == "duplicate" and isinstance(params, list) and params:
            params.append(json.loads(json.dumps(draw(st.sampled_from(params)))))
        elif kind == "copy_entry" and isinstance(params, list) and params:
            params.insert(0, {"zip": [json.loads(json.dumps(p)) for p in params[:2]]})
    return data


@pytest.mark.slow
@settings(FUZZ, max_examples=max(EXAMPLES // 2, 20))
@given(data=mutated_sweeps())
def test_a_mutated_sweep_loads_or_raises_ilc_error(tmp_path: Path, data) -> None:
    loads_or_ilc_error(lambda: parse_sweep(data, tmp_path, "fuzz.yaml"))


@settings(FUZZ, max_examples=max(EXAMPLES // 3, 20))
@given(source=st.sampled_from(SWEEPS), edits=text_edits)
def test_a_mutated_sweep_text_loads_or_raises_ilc_error(tmp_path: Path, source, edits) -> None:
    original = tmp_path / "original.yaml"  # its base made absolute, then edited
    original.write_text(source.read_text().replace("base: ../", f"base: {source.parent}/../"))
    path = tmp_path / "sweep.yaml"
    path.write_bytes(edited_text(original, edits).encode("utf-8", errors="surrogateescape"))
    loads_or_ilc_error(lambda: load_sweep(path))


# ---- finished sweep folders ---------------------------------------------------------

SMALL_SWEEP = {"name": "fz", "base": str(PAPER / "ex1b_law2b.yaml"),
               "set": {"stop.max_iterations": 2},
               "parameters": [{"path": "feedback.Kp", "values": [10.0, 20.0, 30.0]}]}


@pytest.fixture(scope="module")
def finished_folder(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fuzz_sweep") / "out"
    run_sweep(parse_sweep(SMALL_SWEEP, out.parent, "fz.yaml"), out, InlineBackend())
    return out


def entries(folder: Path) -> list[Path]:
    return sorted(folder.rglob("*"))


junk = st.one_of(st.binary(max_size=64), st.sampled_from(
    [b"", b"[]", b"{}", b"null", b'"x"', b"[" * 50_000, b'{"status": "done"}',
     b'{"status": "done", "files": {}, "config_sha256": ""}', b"\x00" * 1000,
     b"PK\x03\x04", b"- a\n- b\n", b"J: .nan\n"]))
json_values = st.recursive(st.one_of(st.none(), st.booleans(), st.integers(), st.floats(
    allow_nan=False), st.text(max_size=5)), lambda inner: st.one_of(
    st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=5), inner, max_size=3)),
    max_leaves=6)


@st.composite
def folder_damage(draw: st.DrawFn, files: list[str]) -> list[tuple[str, str, Any]]:
    """(kind, relative path, argument) edits of a sweep folder's files."""
    edits = []
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["delete", "truncate", "junk", "flip", "dir", "file",
                                     "link", "fifo", "json_field", "extra"]))
        edits.append((kind, draw(st.sampled_from(files)),
                      draw(junk) if kind == "junk" else draw(st.floats(0, 1)) if kind in (
                          "truncate", "flip") else draw(st.tuples(st.sampled_from(
                              ["status", "files", "config_sha256", "final_J", "iterations",
                               "sweep", "base", "J", "stop_reason"]), json_values))
                      if kind == "json_field" else None))
    return edits


def apply(out: Path, outside: Path, kind: str, rel: str, arg: Any) -> None:
    path = out / rel
    if not (path.exists() or path.is_symlink()) and kind not in ("extra", "file"):
        return
    if not path.parent.is_dir():
        return
    if any(p.is_symlink() for p in (path, *path.parents)) and kind not in (
            "delete", "dir", "file", "link", "fifo"):
        return  # the fuzz itself never writes through a link it made
    if kind in ("delete", "dir", "file", "link", "fifo") and (path.exists() or path.is_symlink()):
        shutil.rmtree(path) if path.is_dir() and not path.is_symlink() else path.unlink()
    if kind == "truncate" and path.is_file():
        path.write_bytes(path.read_bytes()[:int(arg * path.stat().st_size)])
    elif kind == "flip" and path.is_file() and path.stat().st_size:
        data = bytearray(path.read_bytes())
        data[int(arg * (len(data) - 1))] ^= 0x5A
        path.write_bytes(bytes(data))
    elif kind == "junk" and path.is_file():
        path.write_bytes(arg)
    elif kind == "dir":
        path.mkdir()
    elif kind == "file":
        path.write_text("not what was here")
    elif kind == "link":  # to a sentinel outside the sweep folder, which must not change
        path.symlink_to(outside / ("d" if rel.count("/") < 3 else "f"))
    elif kind == "fifo":
        os.mkfifo(path)
    elif kind == "json_field" and path.is_file():
        try:
            data = json.loads(path.read_text())
        except ValueError:
            return
        if isinstance(data, dict):
            data[arg[0]] = arg[1]
            path.write_text(json.dumps(data))
    elif kind == "extra" and path.is_dir():
        (path / "trial_0099.npz").write_bytes(b"extra")


FOLDER_FILES = ["sweep.json", "sweep.csv", "members", "members/m0001",
                "members/m0001/member.json", "members/m0001/config.yaml",
                "members/m0001/summary.json", "members/m0001/trials",
                "members/m0001/trials/trial_0000.npz", "members/m0001/trials/trial_0002.npz",
                "members/m0002/member.json", "members/m0002/trials/trial_0001.npz",
                "members/m0002/.lock"]


@settings(FUZZ, max_examples=max(EXAMPLES // 3, 20))
@given(edits=folder_damage(FOLDER_FILES))
def test_a_rerun_on_a_damaged_sweep_folder_redoes_or_refuses_never_crashes(
        tmp_path: Path, finished_folder: Path, edits) -> None:
    work = Path(tempfile.mkdtemp(dir=tmp_path))  # tmp_path is shared by the examples
    out, outside = work / "out", work / "outside"
    shutil.copytree(finished_folder, out, symlinks=True)
    (outside / "d").mkdir(parents=True)
    (outside / "d" / "keep.txt").write_text("keep")
    (outside / "f").write_text("keep")
    for kind, rel, arg in edits:
        apply(out, outside, kind, rel, arg)
    sweep = parse_sweep(SMALL_SWEEP, work, "fz.yaml")
    tracemalloc.start()
    try:
        with time_limit(60):
            try:
                info = run_sweep(sweep, out, InlineBackend())
            except IlcError as exc:
                assert str(exc).strip() and len(str(exc)) < 2000
                info = None
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < MEMORY
    assert sorted(p.name for p in entries(outside)) == ["d", "f", "keep.txt"]
    assert (outside / "f").read_text() == (outside / "d" / "keep.txt").read_text() == "keep"
    if info is None:
        return
    assert info["done"] + info["failed"] == 3 and info["status"] == "finished"
    with (out / "sweep.csv").open() as f:
        table = {r["member"]: r for r in csv.DictReader(f)}
    for member in sweep.members():  # done means intact; failed says why
        row, folder = table[member.name], out / "members" / member.name
        assert row["status"] in ("done", "failed"), row
        if row["status"] == "done":
            assert damage(folder, read_row(folder), sweep.member_config(member).resolved()
                          ) is None
        else:
            assert row["error"].strip()
