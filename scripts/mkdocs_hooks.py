"""MkDocs hook: a fence marked ```bash runnable (or ```python runnable) renders as a plain
bash (python) block titled so a reader knows a test runs it (tests/test_readme.py)."""

from __future__ import annotations

import re

OPEN = re.compile(r"^(\s*)(`{3,}|~{3,})(.*)$")
TITLE = 'title="runnable: a test runs it on a fresh clone"'


def on_page_markdown(markdown: str, **_: object) -> str:
    """Rewrite the info string of every top-level runnable fence; leave the rest alone."""
    out, fence = [], ""
    for line in markdown.split("\n"):
        m = OPEN.match(line)
        if m and not fence:
            fence = m.group(2)
            info = m.group(3).strip()
            if info in ("bash runnable", "python runnable"):
                line = f"{m.group(1)}{fence}{info.split()[0]} {TITLE}"
        elif m and fence and m.group(2).startswith(fence) and not m.group(3).strip():
            fence = ""
        out.append(line)
    return "\n".join(out)
