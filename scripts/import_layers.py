"""The package's import graph, read with ast: circles and upward imports.

    python scripts/import_layers.py            # prints each problem; exit 1 if any
    python scripts/import_layers.py --figure docs/layers.png   # the picture of the layers

Every first-party import counts, also one inside a function or under TYPE_CHECKING: a lazy
import still ties two modules together. `LAYERS` is the contract: a unit (a top-level module
or a subpackage of `ilc_pin`) may import units of its own layer's row or below, never above.
Inside a row the units must not form a circle either (the circle check is per module).
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

#: Bottom to top. A unit is a subpackage (`model`) or a top-level module (`loop`).
LAYERS: list[tuple[str, list[str]]] = [
    ("records and errors", ["errors", "_version", "trial", "cache", "safe_fs"]),
    ("configuration", ["config"]),
    ("robot model", ["model"]),
    ("simulation", ["sim"]),
    ("measured data", ["io"]),
    ("learning laws", ["learning"]),
    ("storage", ["store"]),
    ("learning loop", ["loop"]),
    ("composition root", ["experiment"]),
    ("applications", ["session", "sweep", "check", "learn"]),
    ("presentation", ["reproduce", "viewer", "plots"]),
    ("command line", ["cli", "__main__"]),
]


def modules(root: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every module of the package at `root`."""
    out = {}
    for f in root.rglob("*.py"):
        parts = list(f.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


def imports(root: Path) -> dict[str, set[str]]:
    """Module -> the package's modules it imports (a package's __init__ only hands names
    on: importing through it counts as importing the module the name comes from when that
    is a module, else the __init__ itself)."""
    mods = modules(root)
    pkg = root.name

    def target(name: str) -> str | None:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, f in mods.items():
        base = m if f.name == "__init__.py" else m.rpartition(".")[0]
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                mod = node.module or ""
                if node.level:
                    b = base
                    for _ in range(node.level - 1):
                        b = b.rpartition(".")[0]
                    mod = f"{b}.{mod}" if mod else b
                names = [f"{mod}.{a.name}" for a in node.names] or [mod]
            for n in names:
                if n == pkg or n.startswith(pkg + "."):
                    t = target(n)
                    if t and t != m and t != pkg:
                        graph[m].add(t)
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    for start in graph:
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on.add(start)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    x = stack.pop()
                    on.discard(x)
                    comp.append(x)
                    if x == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def unit(module: str) -> str:
    """`ilc_pin.model.robot` -> `model`; `ilc_pin.loop` -> `loop`."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def upward(graph: dict[str, set[str]], layers: list[tuple[str, list[str]]] = LAYERS
           ) -> list[str]:
    """Every import of a unit in a higher layer, and every unit the layers do not name."""
    rank = {u: i for i, (_, units) in enumerate(layers) for u in units}
    found = []
    for m, targets in sorted(graph.items()):
        me = unit(m)
        if me and me not in rank:
            found.append(f"{m}: unit '{me}' is in no layer; add it to LAYERS")
            continue
        for t in sorted(targets):
            u = unit(t)
            if me and u in rank and rank[u] > rank[me]:
                found.append(f"{m} imports {t}: '{u}' ({layers[rank[u]][0]}) is above "
                             f"'{me}' ({layers[rank[me]][0]})")
    return found


def figure(path: Path) -> None:
    """Draw the layers, bottom to top, as a PNG: one band per layer, one box per unit
    (with its number of modules), the composition root marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

    pkg = Path(__file__).resolve().parents[1] / "ilc_pin"
    mods = modules(pkg)
    rows = [(name, [u for u in units if u != "_version"]) for name, units in LAYERS]
    fig, ax = plt.subplots(figsize=(9.5, 0.62 * len(rows) + 1.0))
    left, width, h = 2.9, 8.6, 0.78
    for i, (name, units) in enumerate(rows):
        root = "experiment" in units
        band = "#fde9c9" if root else ("#eef3fa" if i % 2 else "#e1eaf6")
        ax.add_patch(FancyBboxPatch((0.05, i + 0.04), left + width, h + 0.1,
                                    boxstyle="round,pad=0.0,rounding_size=0.08",
                                    fc=band, ec="none"))
        ax.text(0.2, i + 0.5, name, va="center", fontsize=10.5, weight="bold",
                color="#7a4a00" if root else "#1f3a5f")
        w = min(2.05, (width - 0.2) / max(len(units), 1) - 0.15)
        for k, u in enumerate(units):
            x = left + 0.1 + k * (w + 0.15)
            is_pkg = (pkg / u).is_dir()
            n = sum(1 for m in mods if m == f"ilc_pin.{u}" or m.startswith(f"ilc_pin.{u}."))
            ax.add_patch(FancyBboxPatch((x, i + 0.16), w, h - 0.18,
                                        boxstyle="round,pad=0.0,rounding_size=0.06",
                                        fc="white", ec="#c07a00" if root else "#4a78b0",
                                        lw=1.4 if root else 1.0))
            label = u + ("/" if is_pkg else ".py")
            ax.text(x + w / 2, i + 0.58 if is_pkg else i + 0.5, label, ha="center",
                    va="center", fontsize=10, family="monospace")
            if is_pkg:
                ax.text(x + w / 2, i + 0.33, f"{n} modules", ha="center", va="center",
                        fontsize=7.5, color="#555555")
    ax.add_patch(FancyArrowPatch((left + width + 0.45, len(rows) - 0.3), (left + width + 0.45, 0.3),
                                 arrowstyle="-|>", mutation_scale=16, lw=1.6, color="#555555"))
    ax.text(left + width + 0.62, len(rows) / 2, "imports point down only", rotation=270,
            va="center", ha="left", fontsize=9, color="#555555")
    ax.set_xlim(0, left + width + 1.0)
    ax.set_ylim(0, len(rows) + 0.05)
    ax.axis("off")
    ax.set_title("ilc_pin: each layer imports only its own layer and the layers below it\n"
                 "(scripts/import_layers.py, LAYERS; orange: the composition root)",
                 fontsize=10.5)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv: list[str]) -> int:
    if argv[:1] == ["--figure"]:
        figure(Path(argv[1]))
        return 0
    graph = imports(Path(__file__).resolve().parents[1] / "ilc_pin")
    problems = [f"circle: {' -> '.join(c)}" for c in circles(graph)] + upward(graph)
    print("\n".join(problems) or "no import circle, no upward import")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
