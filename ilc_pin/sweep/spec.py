"""A sweep file: a base config plus parameters, validated strictly like configs.

    name: ex2a_gain_grid
    base: ../paper/ex2a_law2b.yaml        # relative to this file (or `config:` inline)
    set: {stop.max_iterations: 50}        # overrides applied to every member
    parameters:                           # entries are crossed (first varies slowest)
      - {path: learning.updates[0].Lv, values: [5, 10, 20, 40]}
      - {name: ratio, values: [1, 5, 10]}                 # no path: used by `derived`
      - zip:                                              # zipped: same length, together
          - {path: conditions.seed, values: [1, 2, 3]}
          - {path: time.T, range: {start: 1.0, stop: 3.0, num: 3}}
      - name: plant                                       # seeded random samples
        samples: 100
        seed: 7
        random:
          plant.robot.inertia[*].scale: {uniform: [0.8, 1.2]}   # [*]: every entry
          conditions.seed: {integers: [0, 1000000]}
    derived: {learning.updates[0].Lp: "Lv * ratio"}       # arithmetic of parameter names
    max_members: 20000                    # the member budget (default MAX_MEMBERS)

Member i of the crossed entries is a plain dict of overrides (path -> value); its config
is the base with `set`, the member's values and `derived` applied, validated like a file.
Members are made one at a time (`axes.py`); a sweep of more than the member budget is
refused from the file alone. No config value may be set by two parameters (or `derived`).
"""

from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Iterator, Literal

import numpy as np

from ilc_pin.config.overrides import apply_overrides, format_path, format_value
from ilc_pin.config.safe_yaml import YamlError, check_plain, read_yaml_file
from ilc_pin.config.schema import Field, PositiveInt, SchemaError, section_validator
from ilc_pin.config.sections import Config, Strict, parse_config
from ilc_pin.errors import ConfigError
from ilc_pin.sweep.axes import Axis, make_axis, overlapping, product
from ilc_pin.sweep.expression import Expression, parse_expression, shown

#: Members a sweep may have unless its file (`max_members`) or `--max-members` says more.
MAX_MEMBERS = 10_000
CHUNK = 4096  # range values made at a time
#: Largest |stop - start| of a range or |high - low| of a distribution (numpy draws
#: low + (high - low) * u: the span itself must be a finite float).
MAX_SPAN = sys.float_info.max
INT64 = (-2**63, 2**63 - 1)


class RangeCfg(Strict):
    """num values from start to stop (both included), evenly or (scale: log) by ratio."""

    start: float
    stop: float
    num: PositiveInt
    scale: Literal["linear", "log"] = "linear"

    @section_validator(mode="after")
    def _positive_for_log(self) -> "RangeCfg":
        if not (math.isfinite(self.start) and math.isfinite(self.stop)
                and math.isfinite(self.stop - self.start)):
            raise ValueError(f"start and stop must be finite numbers within +-{MAX_SPAN:g} "
                             "of each other")
        if self.scale == "log" and min(self.start, self.stop) <= 0:
            raise ValueError("a log range needs start > 0 and stop > 0")
        return self

    def values(self) -> Iterator[float]:
        """The values in order, made CHUNK at a time: nothing of size num is held."""
        for k in range(0, self.num, CHUNK):
            yield from (float(x) for x in self.chunk(k, min(CHUNK, self.num - k)))

    def chunk(self, k: int, n: int) -> np.ndarray:
        """Values k .. k+n-1, shape (n,): exactly those of np.linspace (np.geomspace for
        a log range) over the whole range, whose steps this repeats."""
        lo, hi = (math.log10(self.start), math.log10(self.stop)) if self.scale == "log" else (
            self.start, self.stop)
        y = np.arange(k, k + n, dtype=np.float64)
        div, delta = self.num - 1, np.subtract(hi, lo, dtype=np.float64)
        if div > 0:
            step = delta / div
            if step == 0:  # as numpy: denormal steps
                y /= div
                y *= delta
            else:
                y *= step
        else:
            y = y * delta
        y += lo
        if self.num > 1 and k + n == self.num:
            y[-1] = hi
        if self.scale == "log":
            y = np.power(10.0, y)
            if k == 0:
                y[0] = self.start
            if self.num > 1 and k + n == self.num:
                y[-1] = self.stop
        return y



class DistributionCfg(Strict):
    """Exactly one of: uniform [low, high], loguniform [low, high], normal [mean, std],
    integers [low, high) (e.g. noise seeds), choice [values...]."""

    uniform: tuple[float, float] | None = None
    loguniform: tuple[float, float] | None = None
    normal: tuple[float, float] | None = None
    integers: tuple[int, int] | None = None
    choice: Annotated[list[Any], Field(min_length=1)] | None = None

    @section_validator(mode="after")
    def _one(self) -> "DistributionCfg":
        given = [k for k in type(self).section_fields if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of uniform, loguniform, normal, integers, "
                             f"choice (got {', '.join(given) or 'none'})")
        lo, hi = getattr(self, given[0])[:2] if given[0] != "choice" else (0, 1)
        if given[0] == "integers" and not INT64[0] <= lo < hi <= INT64[1]:
            raise ValueError("integers: expected [low, high) with low < high, within the "
                             "64-bit integers (+-9.2e18)")
        if given[0] != "integers" and not (math.isfinite(lo) and math.isfinite(hi)
                                           and math.isfinite(hi - lo)):
            raise ValueError(f"{given[0]}: expected two finite numbers within +-{MAX_SPAN:g} "
                             "of each other")
        if given[0] in ("uniform", "loguniform", "integers") and not lo < hi:
            raise ValueError(f"{given[0]}: expected [low, high] with low < high")
        if given[0] == "loguniform" and lo <= 0:
            raise ValueError("loguniform: low must be > 0")
        if given[0] == "normal" and hi < 0:
            raise ValueError("normal: the standard deviation must be >= 0")
        return self

    def draw(self, rng: np.random.Generator) -> Any:
        """One value; a float draw that is not finite (a huge normal) is a ValueError."""
        value = self._draw(rng)
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f"drew {value}: make the distribution narrower")
        return value

    def _draw(self, rng: np.random.Generator) -> Any:
        if self.uniform:
            return float(rng.uniform(*self.uniform))
        if self.loguniform:
            return float(math.exp(rng.uniform(*map(math.log, self.loguniform))))
        if self.normal:
            return float(rng.normal(*self.normal))
        if self.integers:
            return int(rng.integers(*self.integers))
        return self.choice[int(rng.integers(len(self.choice)))]  # type: ignore[index]


class ParameterCfg(Strict):
    """One swept parameter: `values` or `range` at `path`; seeded `random` samples (paths
    -> distributions, `samples` of them, from `seed`); or a `zip` of parameters of equal
    length. name: its column in sweep.csv (default: the path); labels: how its values are
    shown (e.g. names of learning laws)."""

    name: str | None = None
    path: str | None = None
    values: Annotated[list[Any], Field(min_length=1)] | None = None
    labels: list[str] | None = None
    range: RangeCfg | None = None
    random: dict[str, DistributionCfg] | None = None
    samples: PositiveInt | None = None
    seed: Annotated[int, Field(ge=0)] = 0
    zip: Annotated[list["ParameterCfg"], Field(min_length=1)] | None = None

    @section_validator(mode="after")
    def _kind(self) -> "ParameterCfg":
        kinds = [k for k in ("values", "range", "random", "zip") if getattr(self, k) is not None]
        if len(kinds) != 1:
            raise ValueError("give exactly one of 'values', 'range', 'random' (with "
                             f"'samples') or 'zip' (got {', '.join(kinds) or 'none'})")
        kind = kinds[0]
        if kind in ("values", "range") and self.path is None and self.name is None:
            raise ValueError(f"'{kind}' needs a 'path' (or a 'name' used in 'derived')")
        if kind in ("random", "zip") and self.path is not None:
            why = "its keys are the paths" if kind == "random" else "each entry has its own"
            raise ValueError(f"'{kind}' takes no 'path' ({why})")
        if kind == "random" and (self.samples is None or self.name is None or not self.random):
            raise ValueError("'random' needs 'name', 'samples' and at least one path")
        if self.labels is not None and (kind != "values"
                                        or len(self.labels) != len(self.values or [])):
            raise ValueError("'labels' needs 'values' of the same length")
        if kind == "zip" and len({len(p) for p in self.zip or []}) > 1:
            sizes = ", ".join(f"{p.label}: {len(p)}" for p in self.zip or [])
            raise ValueError(f"zipped parameters must have equal lengths ({sizes})")
        return self

    @property
    def label(self) -> str:
        return self.name or self.path or "zip"

    def __len__(self) -> int:
        if self.values is not None:
            return len(self.values)
        if self.range is not None:
            return self.range.num
        if self.zip is not None:
            return len(self.zip[0])
        return int(self.samples or 0)


class SweepCfg(Strict):
    """A sweep file (see the module docstring). base: a config file relative to the sweep
    file; config: the base config inline (give exactly one)."""

    name: str | None = None
    description: str = ""
    base: str | None = None
    config: dict[str, Any] | None = None
    set: dict[str, Any] = {}
    parameters: Annotated[list[ParameterCfg], Field(min_length=1)]
    derived: dict[str, str] = {}
    max_members: PositiveInt | None = None

    @section_validator(mode="after")
    def _one_base(self) -> "SweepCfg":
        if (self.base is None) == (self.config is None):
            raise ValueError("give exactly one of 'base' (a config file) or 'config' (inline)")
        if self.name is not None and not _NAME.match(self.name):
            raise ValueError(f"'name' {self.name!r} must be a plain folder name (letters, "
                             "digits, '_', '-', '.'; results go to runs/<name>)")
        return self


_NAME = re.compile(r"^[A-Za-z0-9_][\w.-]*$")


# ---- members ------------------------------------------------------------------------

@dataclass(frozen=True)
class Member:
    """One config of a sweep: its index, its column values (for sweep.csv) and the
    overrides (path, value) that make it from the base."""

    index: int
    columns: dict[str, Any]
    overrides: tuple[tuple[str, Any], ...]

    @property
    def name(self) -> str:
        return f"m{self.index:04d}"


@dataclass(frozen=True)
class Sweep:
    """A loaded sweep: the validated file, the base config data and where it came from."""

    cfg: SweepCfg
    base: dict[str, Any]
    base_dir: Path
    source: str
    name: str
    axes: tuple[Axis, ...]
    """Per crossed entry, a lazy axis of its points."""
    derived: tuple[tuple[str, Expression], ...] = ()

    @property
    def size(self) -> int:
        return math.prod(len(a) for a in self.axes)

    @property
    def columns(self) -> list[str]:
        return [c for axis in self.axes for c in axis.columns]

    @property
    def short_columns(self) -> list[str]:
        """Columns without the individual random draws (their sample index stays)."""
        return [c for axis in self.axes for c in axis.columns
                if not axis.random or c in axis.names and c.isidentifier()]

    @property
    def random_columns(self) -> list[str]:
        """Columns of random parameters (their values differ in every member)."""
        return [c for axis in self.axes for c in axis.columns if axis.random]

    def members(self) -> Iterator[Member]:
        """Every member, in order (first parameter varies slowest), made on demand."""
        for i, points in enumerate(product(self.axes)):
            columns = {k: v for p in points for k, v in p.columns.items()}
            sets = [kv for p in points for kv in p.set]
            values = {k: v for p in points for k, v in p.names.items()}
            try:
                derived = [(path, expr.evaluate(values)) for path, expr in self.derived]
            except ConfigError as exc:
                raise ConfigError(f"{self.source}: member {i} ({_describe_columns(columns)})"
                                  f": {exc}") from None
            overrides = tuple(list(self.cfg.set.items()) + sets + derived)
            yield Member(i, columns | {p: v for p, v in derived}, overrides)

    def member_config(self, member: Member) -> Config:
        """The member's validated config (overrides recorded as PATH=VALUE strings)."""
        source = f"{self.source}: member {member.index} ({_describe_columns(member.columns)})"
        try:
            data = apply_overrides(self.base, member.overrides, Config)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None
        data["overrides"] = list(data.get("overrides") or []) + [
            f"{p}={format_value(v)}" for p, v in member.overrides]
        data["name"] = f"{self.name}-{member.name}"
        return parse_config(data, self.base_dir, source)


def _describe_columns(columns: dict[str, Any], limit: int = 200) -> str:
    """The member's values for messages, each cut to 40 characters, all to `limit`."""
    text = ", ".join(f"{k}={_cut(format_value(v), 40)}" for k, v in columns.items())
    return _cut(text, limit)


def _cut(text: str, limit: int) -> str:
    return text if len(text) <= limit else text[:limit - 3] + "..."


# ---- loading --------------------------------------------------------------------------

def parse_sweep(data: Any, base_dir: Path, source: str = "sweep",
                max_members: int | None = None) -> Sweep:
    """Validate sweep data (as loaded from YAML) and its first member's config; relative
    paths are against base_dir. Every path is checked before anything runs.

    max_members: the budget of members (default: the file's `max_members`, else
    MAX_MEMBERS); a larger sweep is refused before any member is made."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a mapping of keys at the top level, got "
                          f"{type(data).__name__}")
    try:
        check_plain(data)
        cfg = SweepCfg.validate(data)
    except YamlError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    except SchemaError as exc:
        msgs = [_describe_sweep_error(e) for e in exc.problems()]
        raise ConfigError(f"{source}: invalid sweep:\n  - " + "\n  - ".join(msgs)) from None
    _check_budget(cfg, max_members, source)
    base, base_from = _base(cfg, base_dir, source)
    origins = {path: "'set'" for path in cfg.set}
    with_set = _apply_named(base, list(cfg.set.items()), origins, source)
    axes = tuple(make_axis(p, with_set, f"parameters[{i}]", source)
                 for i, p in enumerate(cfg.parameters))
    swept = [origin for axis in axes for origin in axis.origins]
    swept += [(path, f"'derived.{path}'") for path in cfg.derived]
    clash = overlapping(swept)
    if clash:
        raise ConfigError(f"{source}: {clash}")
    origins |= dict(swept)
    names = {n for axis in axes for n in axis.names if n.isidentifier()}
    derived = []
    for path, text in cfg.derived.items():
        expr = parse_expression(text, path, source)
        missing = sorted(expr.names - names)
        if missing:
            raise ConfigError(f"{source}: 'derived.{path}': unknown name(s) {missing} in "
                              f"{shown(text)}; parameters are: {', '.join(sorted(names))}")
        derived.append((path, expr))
    sweep = Sweep(cfg, base, base_from, source, cfg.name or Path(source).stem, axes,
                  tuple(derived))
    first = next(sweep.members())
    _apply_named(base, list(first.overrides), origins, source)
    sweep.member_config(first)
    return sweep


def _check_budget(cfg: SweepCfg, max_members: int | None, source: str) -> None:
    """Refuse a sweep of more members than the budget, from the file alone (no member,
    no range and no sample is made before)."""
    limit = max_members or cfg.max_members or MAX_MEMBERS
    size = math.prod(len(p) for p in cfg.parameters)
    if size > limit:
        sizes = " x ".join(f"{len(p)} ({p.label})" for p in cfg.parameters)
        raise ConfigError(
            f"{source}: this sweep has {size:,} members ({sizes[:200]}), more than the "
            f"budget of {limit:,}. Every member is validated before the sweep starts and "
            "writes its own result folder; make the sweep smaller, or raise the budget with "
            "'max_members: N' in the sweep file or `ilc-pin sweep --max-members N`")


def _apply_named(base: dict[str, Any], pairs: list[tuple[str, Any]], origins: dict[str, str],
                 source: str) -> dict[str, Any]:
    """Apply overrides in order; an unknown path names the sweep field it came from."""
    data = base
    for path, value in pairs:
        try:
            data = apply_overrides(data, [(path, value)], Config)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {origins.get(path, repr(path))}: {exc}") from None
    return data


def load_sweep(path: str | Path, max_members: int | None = None) -> Sweep:
    """Read a sweep file safely and validate it and its first member; `ConfigError`.
    max_members: raises the member budget (see `parse_sweep`)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"sweep file not found: {path}")
    try:
        data = read_yaml_file(path)
    except YamlError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    return parse_sweep(data, path.resolve().parent, str(path), max_members)


def _base(cfg: SweepCfg, base_dir: Path, source: str) -> tuple[dict[str, Any], Path]:
    if cfg.config is not None:
        return cfg.config, base_dir
    path = Path(cfg.base or "").expanduser()
    path = path if path.is_absolute() else base_dir / path
    if not path.is_file():
        raise ConfigError(f"{source}: 'base': config file not found: {path} (a path "
                          "relative to the sweep file)")
    try:
        data = read_yaml_file(path)
    except YamlError as exc:
        raise ConfigError(f"{source}: 'base': {path}: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: 'base': {path} is not a config (a mapping of keys)")
    data.setdefault("name", path.stem)
    return data, path.resolve().parent


def _describe_sweep_error(err: dict[str, Any]) -> str:
    loc = tuple(err["loc"])
    path = format_path(loc)
    if err["type"] == "extra_forbidden":
        model: Any = SweepCfg
        for part in loc[:-1]:
            if isinstance(part, str) and part in getattr(model, "section_fields", {}):
                ann = model.section_fields[part].annotation
                model = next((m for m in (SweepCfg, ParameterCfg, RangeCfg, DistributionCfg)
                              if m.__name__ in repr(ann)), model)
        keys = ", ".join(getattr(model, "section_fields", {}))
        return f"unknown key '{loc[-1]}' in '{format_path(loc[:-1])}'; allowed keys: {keys}"
    if err["type"] == "missing":
        return f"missing required key '{path}'"
    if err["type"] == "too_short":
        return f"'{path}' is empty: give at least one entry"
    return f"'{path}': {err['msg']}" + (
        f" (got {_cut(repr(err['input']), 80)})" if not isinstance(err.get("input"),
                                                                (dict, list)) else "")
