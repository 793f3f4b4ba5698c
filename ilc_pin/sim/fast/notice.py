"""The "compiled loop unavailable" notice is shown once per machine, not on every run.

A marker file in the cache folder records that the user has been told (by the set-up
command `python -m ilc_pin.sim.fast` or by the first run that fell back to the Python loop).
"""

from __future__ import annotations

from pathlib import Path

from ilc_pin.cache import touch
from ilc_pin.sim.fast.build import cache_root

MARKER = "python-loop-notice-shown"


def _marker() -> Path:
    return cache_root() / MARKER


def shown() -> bool:
    return _marker().exists()


def mark_shown() -> None:
    """Remember that the fallback was reported; a cache that cannot be written is ignored
    (the notice then repeats, which is harmless)."""
    touch(_marker())  # False (ignored) if not writable; never through a link
