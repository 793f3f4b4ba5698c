"""The crossed entries of a sweep as lazy axes: each makes its points on demand, so a
sweep of a million members holds no list of them (a `range` makes its values a chunk at
a time; random samples are drawn again from their seed whenever the axis is walked).

A point is what one value of an entry sets: its columns in sweep.csv, its names usable in
`derived`, and the overrides (path, value) it applies.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Iterator, Sequence

import numpy as np

from ilc_pin.config.overrides import parse_path
from ilc_pin.errors import ConfigError

# The entries come from spec.py, which imports this module: they are typed by what is
# read of them (`ParameterCfg`: values, labels, range, random, samples, seed, zip, path;
# `DistributionCfg`: draw(rng)), not by an import back.
ParameterCfg = DistributionCfg = Any


@dataclass(frozen=True)
class Point:
    """One value of a crossed entry (a zip: one value of each of its parts)."""

    columns: dict[str, Any]
    names: dict[str, Any]
    set: tuple[tuple[str, Any], ...]


@dataclass(frozen=True)
class Axis:
    """A crossed entry: its length, its columns and a fresh iterator over its points.

    origins: (config path, how errors name where it came from) of each value it sets."""

    size: int
    columns: tuple[str, ...]
    names: tuple[str, ...]
    random: bool
    make: Callable[[], Iterator[Point]] = field(repr=False)
    origins: tuple[tuple[str, str], ...] = ()

    def __len__(self) -> int:
        return self.size

    def __iter__(self) -> Iterator[Point]:
        return self.make()


def product(axes: Sequence[Axis]) -> Iterator[tuple[Point, ...]]:
    """The crossed points, first axis slowest, without holding any axis in memory
    (`itertools.product` would store each axis as a tuple first)."""
    if not axes:
        yield ()
        return
    for point in axes[0]:
        for rest in product(axes[1:]):
            yield (point, *rest)


def make_axis(p: ParameterCfg, base: dict[str, Any], where: str, source: str) -> Axis:
    """The axis of one entry of `parameters` (`where`: e.g. "parameters[2]")."""
    if p.zip is not None:
        return _zip_axis([make_axis(z, base, f"{where}.zip[{j}]", source)
                          for j, z in enumerate(p.zip)])
    if p.random is not None:
        return _random_axis(p, base, where, source)
    if p.path is not None:
        try:
            parse_path(p.path)
        except ConfigError as exc:
            raise ConfigError(f"{source}: '{where}.path': {exc}") from None
    listed, shown, label, path = p.values, p.labels, p.label, p.path

    def points() -> Iterator[Point]:
        values = listed if listed is not None else p.range.values()  # type: ignore[union-attr]
        for i, v in enumerate(values):
            yield Point({label: shown[i] if shown else v}, {label: v},
                        ((path, v),) if path else ())
    return Axis(len(p), (label,), (label,), False, points,
                ((path, f"'{where}.path'"),) if path else ())


def _zip_axis(parts: list[Axis]) -> Axis:
    def points() -> Iterator[Point]:
        for pts in zip(*parts):
            yield Point({k: v for pt in pts for k, v in pt.columns.items()},
                        {k: v for pt in pts for k, v in pt.names.items()},
                        tuple(kv for pt in pts for kv in pt.set))
    return Axis(parts[0].size, tuple(c for a in parts for c in a.columns),
                tuple(n for a in parts for n in a.names), any(a.random for a in parts),
                points, tuple(o for a in parts for o in a.origins))


def _random_axis(p: ParameterCfg, base: dict[str, Any], where: str, source: str) -> Axis:
    """Sample s draws every path in file order from one generator seeded by `seed`, so
    more samples keep the first ones."""
    paths: list[tuple[str, DistributionCfg]] = []
    origins: list[tuple[str, str]] = []
    for pattern, dist in (p.random or {}).items():
        for path in _expand_star(pattern, base, f"{where}.random", source):
            origins.append((path, f"'{where}.random'" + (f" ('{pattern}')" if "[*]" in pattern
                                                          else "")))
            paths.append((path, dist))
    name, samples, seed = str(p.name), int(p.samples or 0), p.seed

    def draw(dist: DistributionCfg, rng: np.random.Generator, path: str, s: int) -> Any:
        try:
            return dist.draw(rng)
        except ValueError as exc:
            raise ConfigError(f"{source}: '{where}.random': '{path}', sample {s}: {exc}"
                              ) from None

    def points() -> Iterator[Point]:
        rng = np.random.default_rng(seed)
        for s in range(samples):
            draws = tuple((path, draw(dist, rng, path, s)) for path, dist in paths)
            yield Point({name: s} | dict(draws), {name: s} | dict(draws), draws)
    names = (name, *(path for path, _ in paths))
    return Axis(samples, names, names, True, points, tuple(origins))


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


def overlapping(origins: list[tuple[str, str]]) -> str | None:
    """Why two of these (path, origin) set the same config value, or None: the same
    path twice, or one path inside another (`learning.updates` and
    `learning.updates[0].Lp`). sweep.csv would show a value the member never ran with."""
    seen: dict[tuple[Any, ...], tuple[str, str]] = {}
    for path, origin in origins:
        parts = tuple(parse_path(path))
        for k in range(1, len(parts) + 1):
            if parts[:k] in seen:
                other, where = seen[parts[:k]]
                return _clash(other, where, path, origin)
        if any(key[:len(parts)] == parts for key in seen):
            other, where = next(v for key, v in seen.items() if key[:len(parts)] == parts)
            return _clash(other, where, path, origin)
        seen[parts] = (path, origin)
    return None


def _clash(a: str, where_a: str, b: str, where_b: str) -> str:
    how = "both set" if a == b else "overlap:"
    what = f"'{a}'" if a == b else f"'{a}' and '{b}'"
    return (f"{where_a} and {where_b} {how} {what}; give each config value to one "
            "parameter (vary two together with a 'zip', compute one from others with "
            "'derived')")
