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
    derived: {learning.updates[0].Lp: "Lv * ratio"}       # + - * / ** of parameter names

Member i of the crossed entries is a plain dict of overrides (path -> value); its config
is the base with `set`, the member's values and `derived` applied, validated like a file.
"""

from __future__ import annotations

import ast
import itertools
import math
import operator
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Iterator, Literal

import numpy as np

from ilc_pin.config.sections import Config, Strict, parse_config
from ilc_pin.errors import ConfigError
from ilc_pin.config.overrides import apply_overrides, format_path, format_value, parse_path
from ilc_pin.config.safe_yaml import YamlError, check_plain, read_yaml_file
from ilc_pin.config.schema import Field, PositiveInt, SchemaError, section_validator


class RangeCfg(Strict):
    """num values from start to stop (both included), evenly or (scale: log) by ratio."""

    start: float
    stop: float
    num: PositiveInt
    scale: Literal["linear", "log"] = "linear"

    @section_validator(mode="after")
    def _positive_for_log(self) -> "RangeCfg":
        if self.scale == "log" and min(self.start, self.stop) <= 0:
            raise ValueError("a log range needs start > 0 and stop > 0")
        return self

    def values(self) -> list[float]:
        f = np.geomspace if self.scale == "log" else np.linspace
        return [float(x) for x in f(self.start, self.stop, self.num)]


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
        if given[0] in ("uniform", "loguniform", "integers") and not lo < hi:
            raise ValueError(f"{given[0]}: expected [low, high] with low < high")
        if given[0] == "loguniform" and lo <= 0:
            raise ValueError("loguniform: low must be > 0")
        if given[0] == "normal" and hi < 0:
            raise ValueError("normal: the standard deviation must be >= 0")
        return self

    def draw(self, rng: np.random.Generator) -> Any:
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
    axes: tuple[tuple[dict[str, Any], ...], ...]
    """Per crossed entry, its points: each point maps "column" / "set" to dicts."""

    @property
    def size(self) -> int:
        return math.prod(len(a) for a in self.axes)

    @property
    def columns(self) -> list[str]:
        return [c for axis in self.axes for c in axis[0]["columns"]]

    @property
    def short_columns(self) -> list[str]:
        """Columns without the individual random draws (their sample index stays)."""
        return [c for axis in self.axes for c in axis[0]["columns"]
                if not axis[0]["random"] or c in axis[0]["names"] and c.isidentifier()]

    @property
    def random_columns(self) -> list[str]:
        """Columns of random parameters (their values differ in every member)."""
        return [c for axis in self.axes for c in axis[0]["columns"] if axis[0]["random"]]

    def members(self) -> Iterator[Member]:
        """Every member, in order (first parameter varies slowest), made on demand."""
        for i, points in enumerate(itertools.product(*self.axes)):
            columns = {k: v for p in points for k, v in p["columns"].items()}
            sets = [kv for p in points for kv in p["set"]]
            values = {k: v for p in points for k, v in p["names"].items()}
            derived = [(path, _evaluate(expr, values, path)) for path, expr in
                       self.cfg.derived.items()]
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


def _describe_columns(columns: dict[str, Any]) -> str:
    return ", ".join(f"{k}={format_value(v)}" for k, v in columns.items())


# ---- loading --------------------------------------------------------------------------

def parse_sweep(data: Any, base_dir: Path, source: str = "sweep") -> Sweep:
    """Validate sweep data (as loaded from YAML) and its first member's config; relative
    paths are against base_dir. Every path is checked before anything runs."""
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
    base, base_from = _base(cfg, base_dir, source)
    origins = {path: "'set'" for path in cfg.set}
    with_set = _apply_named(base, list(cfg.set.items()), origins, source)
    axes = tuple(_points(p, with_set, f"parameters[{i}]", source, origins)
                 for i, p in enumerate(cfg.parameters))
    names = {n for axis in axes for n in axis[0]["names"] if n.isidentifier()}
    for path, expr in cfg.derived.items():
        origins[path] = "'derived'"
        missing = sorted(_names_in(expr, f"derived.{path}", source) - names)
        if missing:
            raise ConfigError(f"{source}: 'derived.{path}': unknown name(s) {missing} in "
                              f"{expr!r}; parameters are: {', '.join(sorted(names))}")
    sweep = Sweep(cfg, base, base_from, source, cfg.name or Path(source).stem, axes)
    first = next(sweep.members())
    _apply_named(base, list(first.overrides), origins, source)
    sweep.member_config(first)
    return sweep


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


def load_sweep(path: str | Path) -> Sweep:
    """Read a sweep file safely and validate it and its first member; `ConfigError`."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"sweep file not found: {path}")
    try:
        data = read_yaml_file(path)
    except YamlError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    return parse_sweep(data, path.resolve().parent, str(path))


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


def _points(p: ParameterCfg, base: dict[str, Any], where: str, source: str,
            origins: dict[str, str]) -> tuple[dict[str, Any], ...]:
    """The points of one crossed entry: dicts with columns, names, set (path, value)."""
    if p.zip is not None:
        parts = [_points(z, base, f"{where}.zip[{j}]", source, origins)
                 for j, z in enumerate(p.zip)]
        return tuple({k: _merge(pt, k) for k in ("columns", "names", "set")} | {"random": any(
            x["random"] for x in pt)} for pt in zip(*parts))
    if p.random is not None:
        return _random_points(p, base, where, source, origins)
    values = p.values if p.values is not None else p.range.values()  # type: ignore[union-attr]
    if p.path is not None:
        parse_path(p.path)
        origins[p.path] = f"'{where}.path'"
    shown = p.labels or values
    return tuple({"columns": {p.label: s}, "names": {p.label: v},
                  "set": [(p.path, v)] if p.path else [], "random": False}
                 for v, s in zip(values, shown))


def _merge(points: tuple[dict[str, Any], ...], key: str) -> Any:
    if key == "set":
        return [kv for pt in points for kv in pt["set"]]
    return {k: v for pt in points for k, v in pt[key].items()}


def _random_points(p: ParameterCfg, base: dict[str, Any], where: str, source: str,
                   origins: dict[str, str]) -> tuple[dict[str, Any], ...]:
    """Sample s draws every path in file order from one generator seeded by `seed`, so
    more samples keep the first ones."""
    paths: list[tuple[str, DistributionCfg]] = []
    for pattern, dist in (p.random or {}).items():
        for path in _expand_star(pattern, base, f"{where}.random", source):
            origins[path] = f"'{where}.random'" + (f" ('{pattern}')" if "[*]" in pattern
                                                    else "")
            paths.append((path, dist))
    rng = np.random.default_rng(p.seed)
    points = []
    for s in range(int(p.samples or 0)):
        draws = [(path, dist.draw(rng)) for path, dist in paths]
        points.append({"columns": {str(p.name): s} | dict(draws), "names": {str(p.name): s}
                       | {path: v for path, v in draws}, "set": draws, "random": True})
    return tuple(points)


def _expand_star(pattern: str, base: dict[str, Any], where: str, source: str) -> list[str]:
    """`plant.robot.inertia[*].scale` -> one path per entry of that list in the base."""
    if "[*]" not in pattern:
        return [pattern]
    head, _, tail = pattern.partition("[*]")
    node: Any = base
    for part in parse_path(head):
        node = node.get(part) if isinstance(node, dict) else (
            node[part] if isinstance(node, list) and isinstance(part, int) and part < len(node)
            else None)
    if not isinstance(node, list) or not node:
        raise ConfigError(f"{source}: '{where}': '{pattern}': '{head}' is not a list with "
                          "entries in the base config; list the entries there (e.g. every "
                          "link with scale 1.0) to draw a value for each")
    return [path for i in range(len(node))
            for path in _expand_star(f"{head}[{i}]{tail}", base, where, source)]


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
        f" (got {err['input']!r})" if not isinstance(err.get("input"), (dict, list)) else "")


# ---- derived values: a tiny arithmetic language, no eval ---------------------------

_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
        ast.Div: operator.truediv, ast.Pow: operator.pow, ast.USub: operator.neg,
        ast.UAdd: operator.pos}


def _parse_expr(expr: str, where: str, source: str) -> ast.AST:
    try:
        tree = ast.parse(expr, mode="eval").body
    except SyntaxError:
        tree = None
    allowed = (ast.BinOp, ast.UnaryOp, ast.Constant, ast.Name, ast.operator, ast.unaryop,
               ast.Load)
    if tree is None or not all(isinstance(n, allowed) for n in ast.walk(tree)) or any(
            isinstance(n, ast.Constant) and not isinstance(n.value, (int, float))
            for n in ast.walk(tree)):
        raise ConfigError(f"{source}: '{where}': {expr!r} is not an arithmetic expression "
                          "of parameter names and numbers (+ - * / **)")
    return tree


def _names_in(expr: str, where: str, source: str) -> set[str]:
    return {n.id for n in ast.walk(_parse_expr(expr, where, source)) if isinstance(n, ast.Name)}


def _evaluate(expr: str, values: dict[str, Any], where: str) -> float | int:
    def ev(node: ast.AST) -> Any:
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, ast.Name):
            return values[node.id]
        if isinstance(node, ast.UnaryOp):
            return _OPS[type(node.op)](ev(node.operand))
        assert isinstance(node, ast.BinOp)
        return _OPS[type(node.op)](ev(node.left), ev(node.right))

    try:
        value = ev(_parse_expr(expr, where, "sweep"))
        return value if isinstance(value, int) else float(value)  # int * int stays int
    except (TypeError, ZeroDivisionError, OverflowError) as exc:
        raise ConfigError(f"'derived.{where}': cannot evaluate {expr!r} with "
                          f"{values}: {exc}") from None

