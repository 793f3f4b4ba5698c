"""The guide's pages as mkdocs.yml's navigation lists them, and their fenced blocks (shared by
tests/test_docs.py and tests/test_readme.py)."""

from __future__ import annotations

import re
from pathlib import Path

import yaml

#: An opening fence of three or more backticks, its info string, the body, and the closing
#: fence of the same length: a runnable example shown inside a longer fence is not a block.
FENCE = re.compile(r"^(?P<fence>`{3,})(?P<info>[^`\n]*)\n(?P<body>.*?)^(?P=fence)[ \t]*$",
                   re.MULTILINE | re.DOTALL)
RUNNABLE = ("bash runnable", "python runnable")


def blocks(text: str) -> list[tuple[str, str]]:
    """(info string, body) of every top-level fenced block, in order."""
    return [(m.group("info").strip(), m.group("body")) for m in FENCE.finditer(text)]


def runnable_blocks(text: str) -> list[tuple[str, str]]:
    """(language, body) of every block whose info string is exactly `bash runnable` or
    `python runnable`."""
    return [(info.split()[0], body) for info, body in blocks(text) if info in RUNNABLE]


def nav_pages(root: Path) -> list[str]:
    """The pages of mkdocs.yml's `nav`, in reading order, relative to its docs_dir."""
    config = yaml.safe_load((root / "mkdocs.yml").read_text())
    out: list[str] = []

    def walk(node: object) -> None:
        if isinstance(node, str):
            if not node.startswith(("http://", "https://")):
                out.append(node)
        elif isinstance(node, list):
            for item in node:
                walk(item)
        elif isinstance(node, dict):
            for value in node.values():
                walk(value)

    walk(config.get("nav", []))
    return out


def docs_dir(root: Path) -> Path:
    config = yaml.safe_load((root / "mkdocs.yml").read_text())
    return root / config.get("docs_dir", "docs")


def all_pages(root: Path) -> list[str]:
    """Every Markdown page under docs_dir, relative to it."""
    base = docs_dir(root)
    return sorted(p.relative_to(base).as_posix() for p in base.rglob("*.md"))
