"""Is a finished sweep member still what its worker wrote? Checked before a re-run of the
sweep skips it.

When a member finishes, its worker stores in member.json the SHA-256 of the config it
ran (`fingerprint`) and the size and SHA-256 of every file of its result folder
(`manifest`: config.yaml, summary.json, trials/*.npz). A re-run calls the member done only
if the config it would run now has the same fingerprint, every listed file is there, is a
regular file and has the same bytes, no trial file was added, and the row agrees with
summary.json. A member.json without a manifest (written before ilc_pin stored one) is
checked by reading the whole folder (`load_run`) instead.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import stat
from pathlib import Path
from typing import Any

#: Files of a result folder the manifest covers (plus every trials/trial_*.npz).
TOP_FILES = ("config.yaml", "summary.json")
#: The row's fields that summary.json determines (`member.summary_row`).
SUMMARY_FIELDS = ("stop_reason", "converged", "iterations", "final_J", "best_J",
                  "best_trial")
_CHUNK = 1 << 20


def fingerprint(config: dict[str, Any]) -> str:
    """SHA-256 of a resolved config as canonical JSON (the same after a JSON round trip)."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def manifest(folder: Path) -> dict[str, list[Any]]:
    """{relative path: [size in bytes, SHA-256]} of the folder's result files."""
    names = [n for n in TOP_FILES if _regular(folder / n)]
    trials = folder / "trials"
    if _is_dir(trials):
        names += sorted(f"trials/{p.name}" for p in trials.iterdir()
                        if p.name.startswith("trial_") and p.suffix == ".npz")
    return {name: _digest(folder / name) for name in names}


def damage(folder: Path, row: dict[str, Any], config: dict[str, Any]) -> str | None:
    """Why a member whose row says done is not done as it stands (one phrase), or None."""
    files = row.get("files")
    if not isinstance(files, dict) or not isinstance(row.get("config_sha256"), str):
        return _read_whole(folder, row)
    if row["config_sha256"] != fingerprint(config):
        return ("it ran another config than this sweep now gives it (the sweep's base or "
                "ilc_pin changed)")
    try:
        now = manifest(folder)
    except OSError as exc:
        return f"its files cannot be read ({exc.strerror or exc})"
    for name, entry in files.items():
        if name not in now:
            return f"{name} is missing"
        if list(now[name]) != list(entry):
            return f"{name} changed since the member finished"
    added = sorted(set(now) - set(files))
    if added:
        return f"{added[0]} was added after the member finished"
    return _summary_disagrees(folder, row)


def summary_row(summary: dict[str, Any]) -> dict[str, Any]:
    """A finished run's row in sweep.csv, from its summary."""
    J = summary.get("J") or [None]
    return {"status": "done", "stop_reason": summary.get("stop_reason"),
            "converged": bool(summary.get("converged")),
            "iterations": summary.get("iterations"), "final_J": J[-1],
            "best_J": summary.get("best_J"), "best_trial": summary.get("best_trial"),
            "error": ""}


def _summary_disagrees(folder: Path, row: dict[str, Any]) -> str | None:
    from ilc_pin.errors import ResultsError
    from ilc_pin.store.results import read_summary

    try:
        expected = summary_row(read_summary(folder))
    except ResultsError as exc:
        return str(exc)
    for key in SUMMARY_FIELDS:
        if not _same(row.get(key), expected.get(key)):
            return (f"member.json gives {key} = {_short(row.get(key))}, its summary.json "
                    f"{_short(expected.get(key))}")
    return None


def _read_whole(folder: Path, row: dict[str, Any]) -> str | None:
    """The check of a member.json without a manifest: the whole folder must read back."""
    from ilc_pin.errors import ResultsError
    from ilc_pin.store.results import load_run

    try:
        load_run(folder)
    except ResultsError as exc:
        return str(exc)
    return _summary_disagrees(folder, row)


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return a == b and type(a) is type(b) or (a is None and b is None)


def _short(value: Any) -> str:
    text = json.dumps(value, default=str)
    return text if len(text) <= 40 else text[:37] + "..."


def _regular(path: Path) -> bool:
    try:
        return stat.S_ISREG(os.lstat(path).st_mode)
    except OSError:
        return False


def _is_dir(path: Path) -> bool:
    try:
        return stat.S_ISDIR(os.lstat(path).st_mode)
    except OSError:
        return False


def _digest(path: Path) -> list[Any]:
    """[size, SHA-256] of a regular file, read without following a link (OSError else)."""
    fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise OSError(0, "not a regular file")
        h = hashlib.sha256()
        while chunk := os.read(fd, _CHUNK):
            h.update(chunk)
        return [info.st_size, h.hexdigest()]
    finally:
        os.close(fd)
