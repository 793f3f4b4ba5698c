"""Atomic, durable file writes whose fsync runs in background threads.

Writing a file durably means: write a temporary file, fsync it, rename it over the target.
The fsync is what costs (a journal commit, milliseconds each); done one after another it
dominates a run of short trials. `Writer` does the first step in the caller's thread and
hands the fsync and the rename to a few worker threads: fsyncs that wait together share
the file system's commits, and the caller goes on with the next trial meanwhile.

Renames happen in submission order (each waits for the one before), so a reader never sees
summary k before trial k, nor an older summary replace a newer one. `close()` returns once
every submitted file is durable at its name, and re-raises the first error.
"""

from __future__ import annotations

import os
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any, Callable

from ilc_pin import safe_fs

#: Worker threads: enough fsyncs in flight to share commits; they only wait on the disk.
THREADS = 4


def temporary_file(path: Path, write: Callable[[Any], Any], suffix: str,
                   root: Path | None = None) -> str:
    """Write through `write(file)` into a new temporary file beside path; returns its
    name. Nothing is fsynced or renamed yet. The folders below `root` (default: path's
    own folder) must be real folders and path not a link (`safe_fs.check_path`)."""
    fd, tmp = safe_fs.temporary_beside(path, suffix, root)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return tmp


class Writer:
    """Durable atomic writes, fsynced and renamed in the background, in order."""

    def __init__(self, threads: int = THREADS) -> None:
        self._pool = ThreadPoolExecutor(threads, thread_name_prefix="ilc_pin-writer")
        self._last: Future[None] | None = None
        self._pending: list[Future[None]] = []

    def write(self, path: Path, write: Callable[[Any], Any], suffix: str,
              root: Path | None = None) -> None:
        """Write path atomically: its content now, durable at its name soon (by close()).
        Raises the error of an earlier write that failed."""
        self._raise_failures()
        tmp = temporary_file(path, write, suffix, root)
        before = self._last
        future = self._pool.submit(self._commit_after, tmp, path, before)
        self._last = future
        self._pending.append(future)

    @staticmethod
    def _commit_after(tmp: str, path: Path, before: Future[None] | None) -> None:
        try:
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)  # concurrently with the writes before this one
            finally:
                os.close(fd)
            if before is not None:
                before.exception()  # waits; its failure is reported by close(), not here
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def _raise_failures(self) -> None:
        done = [f for f in self._pending if f.done()]
        self._pending = [f for f in self._pending if not f.done()]
        for f in done:
            f.result()

    def close(self) -> None:
        """Wait until every write is durable at its name; raise the first failure."""
        self._pool.shutdown(wait=True)
        pending, self._pending = self._pending, []
        for f in pending:
            f.result()

    def __enter__(self) -> Writer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
