"""Line edits of a YAML text for the fuzz tests: insert a piece at a place, delete,
duplicate or indent a line (test_fuzz_config.py, test_safe_yaml.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence


def edited_text(source: Path, edits: Sequence[tuple[str, float, str]]) -> str:
    """source's text with each (kind, where in [0, 1], piece) edit applied in order."""
    lines = source.read_text().splitlines(keepends=True)
    for kind, where, piece in edits:
        i = min(int(where * len(lines)), len(lines) - 1)
        if kind == "insert":
            col = int(where * 1000) % (len(lines[i]) + 1)
            lines[i] = lines[i][:col] + piece + lines[i][col:]
        elif kind == "delete" and len(lines) > 1:
            del lines[i]
        elif kind == "duplicate":
            lines.insert(i, lines[i])
        else:
            lines[i] = "  " + lines[i]
    return "".join(lines)
