"""Fuzzing configs: any mutation of a shipped config (types, keys, nesting, values, the YAML
text itself) either loads and builds, or raises `IlcError`; never another exception, never
a hang. `ilc-pin run` on a mutated small config exits 0 or 2, never with a traceback."""

from __future__ import annotations

import contextlib
import functools
import math
import os
import signal
import tempfile
import time
from pathlib import Path
from typing import Any, Iterator

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import PAPER
from text_edits import edited_text
from ilc_pin.cli import main
from ilc_pin.config.sections import load_config
from ilc_pin.errors import IlcError
from ilc_pin.experiment import build_experiment
from ilc_pin.sweep.spec import load_sweep

SHIPPED = sorted(PAPER.glob("**/*.yaml")) + sorted(PAPER.parent.glob("*.yaml"))
SMALL = [p for p in SHIPPED if "planar" in p.read_text() and "ur5" not in p.read_text()]
EXAMPLES = int(os.environ.get("ILC_FUZZ_EXAMPLES", "150"))  # more for a long fuzz by hand
FUZZ = settings(max_examples=EXAMPLES, deadline=None,
                derandomize=not os.environ.get("ILC_FUZZ_RANDOM"),
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


@contextlib.contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Fail (instead of hanging the suite) if the block runs longer than `seconds`. The
    alarm it replaces (pytest-timeout's per-test limit) is set again afterwards with the time
    it had left, so both limits hold."""
    def alarm(*_: Any) -> None:
        raise TimeoutError(f"took more than {seconds} s: a hang")
    previous = signal.signal(signal.SIGALRM, alarm)
    start = time.monotonic()
    left, _ = signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        if left > 0:
            signal.setitimer(signal.ITIMER_REAL, max(left - (time.monotonic() - start), 1e-3))


scalars = st.one_of(
    st.booleans(), st.none(), st.integers(-3, 3), st.integers(), st.integers(-2**70, 2**70),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, -0.0, 1e-300, 1e308,
                                                                      0.5, 2.0, 1.0e-6]),
    st.text(max_size=8), st.sampled_from(["1e3", "0.005", "yes", "circle", "law", "urdf",
                                          "joint1", "x" * 5000, "a\x00b", "planar_2link"]))
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=8)


def paths(data: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every path into nested dicts and lists (the root excluded)."""
    out = []
    items = data.items() if isinstance(data, dict) else enumerate(data) if isinstance(
        data, list) else []
    for k, v in items:
        out.append(prefix + (k,))
        out += paths(v, prefix + (k,))
    return out


def container(data: Any, path: tuple[Any, ...]) -> Any:
    for part in path[:-1]:
        data = data[part]
    return data


@st.composite
def mutated_configs(draw: st.DrawFn, files: list[Path]) -> dict[str, Any]:
    data = yaml.safe_load(draw(st.sampled_from(files)).read_text())
    for _ in range(draw(st.integers(1, 3))):
        where = paths(data)
        path = draw(st.sampled_from(where))
        parent, key = container(data, path), path[-1]
        kind = draw(st.sampled_from(["replace", "delete", "add", "rename", "wrap", "nest",
                                     "ragged", "retype", "retype"]))
        value = parent[key]
        if kind == "replace":
            parent[key] = draw(values)
        elif kind == "ragged" and isinstance(value, list):  # rows of different lengths
            rows = value if value and all(isinstance(r, list) for r in value) else [value]
            rows = [list(r) for r in rows] + [list(rows[0][:draw(st.integers(0, 1))])]
            parent[key] = rows
        elif kind == "retype":  # the same value as another YAML type
            parent[key] = draw(st.sampled_from([
                True, False, str(value), [value], float(value) if isinstance(value, int)
                and not isinstance(value, bool) else value, None]))
        elif kind == "delete":
            del parent[key]
        elif kind == "add" and isinstance(parent, dict):
            parent[draw(st.text(max_size=8))] = draw(values)
        elif kind == "rename" and isinstance(parent, dict):
            parent[str(key)[:-1] + draw(st.sampled_from(["", "s", "_", "X"]))] = parent.pop(key)
        elif kind == "wrap":
            parent[key] = [parent[key]]
        elif kind == "nest":
            parent[key] = {str(key): parent[key]}
    return data


@st.composite
def perturbed_configs(draw: st.DrawFn, files: list[Path]) -> dict[str, Any]:
    """A shipped config with one to three of its numbers scaled, zeroed or negated: odd
    values of the right type, which mostly pass the config check and reach the run."""
    data = yaml.safe_load(draw(st.sampled_from(files)).read_text())
    for _ in range(draw(st.integers(1, 3))):
        numbers = [p for p in paths(data) if type(container(data, p)[p[-1]]) in (int, float)]
        path = draw(st.sampled_from(numbers))
        parent, key = container(data, path), path[-1]
        factor = draw(st.sampled_from([2.0, 0.5, -1.0, 10.0, 1e-3, 1e3, 0.0]))
        value = parent[key] * factor
        parent[key] = int(value) if isinstance(parent[key], int) else value
    return data


def dump(data: Any) -> str:
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=True)


def loads_or_ilc_error(path: Path) -> None:
    with time_limit(30):
        try:
            build_experiment(load_config(path))
        except IlcError as exc:
            assert str(exc).strip(), "an IlcError without a message"


@pytest.mark.slow
@FUZZ
@given(data=mutated_configs(SHIPPED))
def test_a_mutated_config_loads_or_raises_ilc_error(tmp_path: Path, data) -> None:
    path = tmp_path / "c.yaml"
    path.write_text(dump(data))
    loads_or_ilc_error(path)


text_edits = st.lists(st.tuples(st.sampled_from(["insert", "delete", "duplicate", "indent"]),
                                st.floats(0, 1), st.sampled_from(
                                    ["", ":", "- ", "[", "]", "{", "}", "&a ", "*a", "!!int ",
                                     "!!binary ", "'", '"', "\t", "? ", "\n", "%YAML 1.1\n",
                                     "---\n", "\xe9", "<<: *a\n", "1e400", ".nan", "0x1F"])),
                      min_size=1, max_size=4)


@FUZZ
@given(source=st.sampled_from(SHIPPED), edits=text_edits)
def test_a_mutated_yaml_text_loads_or_raises_ilc_error(tmp_path: Path, source, edits) -> None:
    text = edited_text(source, edits)
    path = tmp_path / "c.yaml"
    path.write_bytes(text.encode("utf-8", errors="surrogateescape"))
    loads_or_ilc_error(path)


#: The share of the examples that must reach the learning loop (write trial 0): a fuzz that
#: never gets past the config check tests nothing of the run. Structural mutations alone
#: reach it 9 % of the time (18 of 200 random examples); with the perturbed numbers as
#: well, 48 % (144 of 300 random), and 12 of the 37 derandomized examples (32 %). For 37
#: random examples (ILC_FUZZ_RANDOM=1) a fifth is about 3 standard deviations below 48 %.
RAN_AT_LEAST = 0.2


def test_run_on_a_mutated_config_exits_0_or_2_with_one_message(tmp_path: Path,
                                                                capsys) -> None:
    """Each example runs in a fresh folder (one folder for all would refuse every run after
    the first with "already holds N trial files")."""
    ran: list[bool] = []

    @settings(FUZZ, max_examples=max(EXAMPLES // 4, 10))
    @given(data=st.one_of(perturbed_configs(SMALL), mutated_configs(SMALL)))
    def one(data: dict[str, Any]) -> None:
        if isinstance(data.get("stop"), dict):  # keep each run short: at most 2 trials
            data["stop"]["max_iterations"] = 1
        grid = data.get("time")
        if isinstance(grid, dict) and all(isinstance(grid.get(k), (int, float)) and not
                                          isinstance(grid.get(k), bool) for k in ("T", "dt")):
            if grid["dt"] > 0 and math.isfinite(grid["T"]) and grid["T"] / grid["dt"] > 400:
                grid["T"] = 400 * grid["dt"]
        folder = Path(tempfile.mkdtemp(dir=tmp_path))
        path = folder / "c.yaml"
        path.write_text(dump(data))
        capsys.readouterr()
        with time_limit(60):
            code = main(["run", str(path), "--out", str(folder / "run")])
        err = capsys.readouterr().err
        assert code in (0, 2)
        assert "Traceback" not in err
        if code == 2:
            assert err.startswith("error: ")
        ran.append((folder / "run" / "trials" / "trial_0000.npz").is_file())

    one()
    share = sum(ran) / len(ran)
    assert share >= RAN_AT_LEAST, (f"only {sum(ran)} of {len(ran)} mutated configs reached "
                                   "the learning loop")


CONFIGS = PAPER.parent
EVERY = sorted(p for p in CONFIGS.rglob("*.yaml") if p.parent.name != "sweeps")
SWEEPS = sorted((CONFIGS / "sweeps").glob("*.yaml"))


def test_the_shipped_configs_cover_every_folder_of_configs() -> None:
    folders = {p.parent for p in EVERY + SWEEPS}
    assert folders == {d for d in [CONFIGS, *CONFIGS.rglob("*")] if d.is_dir()}
    assert {"robot", "noilc", "templates", "sweeps", "paper", "readings"} <= {
        d.name for d in folders}


@pytest.mark.parametrize("path", EVERY, ids=lambda p: str(p.relative_to(CONFIGS)))
def test_every_shipped_config_builds(path: Path) -> None:
    """Every config in configs/ (the templates name a robot, the Panda, in robot.source)
    builds its experiment: any error fails, a ConfigError included."""
    with time_limit(120):
        build_experiment(load_config(path))


loaded_sweep = functools.cache(load_sweep)
MEMBERS = [(path, member) for path in SWEEPS for member in load_sweep(path).members()]


def test_every_shipped_sweep_has_its_members() -> None:
    for path in SWEEPS:
        sweep = load_sweep(path)
        assert sum(p == path for p, _ in MEMBERS) == sweep.size > 1


@pytest.mark.slow  # 312 members; the 100 norm-optimal ones linearize (about 1 s each)
@pytest.mark.parametrize("path,member", MEMBERS,
                         ids=[f"{p.stem}-{m.name}" for p, m in MEMBERS])
def test_every_member_of_every_shipped_sweep_builds(path: Path, member) -> None:
    with time_limit(120):
        build_experiment(loaded_sweep(path).member_config(member))
