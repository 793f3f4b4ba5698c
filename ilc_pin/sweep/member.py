"""One sweep member, run where the worker is: plain config data in, a result row out.

The worker parses the config and builds its own models (nothing but plain data crosses
process or machine boundaries), runs it into a normal result folder, and writes the row
to `member.json` in that folder before returning it, so a finished member survives the
coordinator. A member that fails (bad input, a crash in the run) gives a row with the
error; it never raises.
"""

from __future__ import annotations

import json
import logging
import os
import socket
import stat
import threading
import time
import traceback
from pathlib import Path
from typing import Any

from ilc_pin.sweep.integrity import fingerprint, manifest, summary_row

log = logging.getLogger(__name__)

MEMBER_FILE = "member.json"
ROW_FIELDS = ("status", "stop_reason", "iterations", "final_J", "best_J", "best_trial",
              "wall_time", "error")

_watching: set[int] = set()


def run_member(config: dict[str, Any] | str, folder: str,
               watch_pid: int | None = None) -> dict[str, Any]:
    """Run one member's resolved config (plain data, or that data as a JSON string) into
    `folder` (resuming an unfinished run there); returns its row. watch_pid: exit this worker process when that process (the local
    coordinator) is gone, so a killed sweep leaves no stray writers."""
    if watch_pid is not None:
        _watch(watch_pid)
    start = time.perf_counter()
    out = Path(folder)
    if isinstance(config, str):
        config = json.loads(config)
    try:
        from ilc_pin.store.lock import folder_lock

        with folder_lock(out, "sweep member"):  # held until member.json is written
            return _run_locked(config, out, start)
    except Exception as exc:  # noqa: BLE001 (e.g. another process holds the folder)
        return {"status": "failed", "error": f"{type(exc).__name__}: {exc}",
                "wall_time": round(time.perf_counter() - start, 4), "worker": _worker()}


def _run_locked(config: dict[str, Any], out: Path, start: float) -> dict[str, Any]:
    try:
        from threadpoolctl import threadpool_limits

        from ilc_pin.config.sections import parse_config
        from ilc_pin.learn import run_config
        from ilc_pin.store.results import list_trials

        with threadpool_limits(1):  # one BLAS thread: same numbers on every backend
            summary, _ = run_config(parse_config(config), out, resume=bool(list_trials(out)))
        # what a re-run of the sweep checks before it calls this member done
        row = summary_row(summary) | {"config_sha256": fingerprint(config),
                                      "files": manifest(out)}
    except Exception as exc:  # noqa: BLE001 (a failed member is a row, not a crash)
        log.debug("member %s failed:\n%s", out, traceback.format_exc())
        row = {"status": "failed", "error": f"{type(exc).__name__}: {exc}"}
    row |= {"wall_time": round(time.perf_counter() - start, 4), "worker": _worker()}
    _write_row(out, row)
    return row


def _worker() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


#: Largest member.json read back [bytes] (a real one, with its manifest, is a few kB).
MAX_ROW_BYTES = 4_000_000


def read_row(folder: Path) -> dict[str, Any] | None:
    """The row a worker wrote, or None (not run, unfinished, unreadable, not a regular
    file or larger than MAX_ROW_BYTES)."""
    try:
        fd = os.open(Path(folder) / MEMBER_FILE, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError:
        return None
    try:
        with os.fdopen(fd, "rb") as f:
            info = os.fstat(f.fileno())
            if not stat.S_ISREG(info.st_mode) or info.st_size > MAX_ROW_BYTES:
                return None
            row = json.loads(f.read(MAX_ROW_BYTES))
    except (OSError, ValueError, RecursionError):
        return None
    return row if isinstance(row, dict) else None


def _write_row(out: Path, row: dict[str, Any]) -> None:
    from ilc_pin.store.results import write_json

    try:
        write_json(out / MEMBER_FILE, row)
    except (OSError, ValueError) as exc:  # the coordinator still gets the row
        log.warning("cannot write %s: %s", out / MEMBER_FILE, exc)


def _watch(pid: int) -> None:
    """Start (once per process) a thread that ends this process when `pid` is gone."""
    if pid in _watching:
        return
    _watching.add(pid)

    def loop() -> None:
        while True:
            time.sleep(0.5)
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                os._exit(3)
            except PermissionError:  # exists, owned by someone else: not ours to watch
                return

    threading.Thread(target=loop, name="ilc-pin-coordinator-watch", daemon=True).start()
