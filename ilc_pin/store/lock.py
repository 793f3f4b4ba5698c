"""One writer per result folder: `folder_lock(DIR)` holds an exclusive lock on DIR/.lock.

Use it around everything that writes into a folder (a run, a `step` session, a sweep
member):

    from ilc_pin.store.lock import folder_lock

    with folder_lock(out_dir, "run"):
        ...  # write trials, summary.json, config.yaml

A second process that tries to take the lock of the same folder gets a `ResultsError`
(exit code 2 in the CLI) naming the folder and the holder's pid. The lock is an
`fcntl.flock` on an open file: the kernel releases it when the holder exits, however it
exits (even by SIGKILL), so a killed process never leaves a folder stuck. The .lock file
itself stays (removing it would race with a new holder); only the flock counts.

Within one process the lock is re-entrant (`run_config` takes it, then the learning loop
takes it again). Readers (`plot`, `view`) do not lock. Works on local file systems; NFS
support of flock depends on the server.
"""

from __future__ import annotations

import errno
import fcntl
import os
import stat
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from ilc_pin import safe_fs
from ilc_pin.errors import ResultsError

LOCK_NAME = ".lock"

_held: dict[str, int] = {}  # resolved folder -> depth, for re-entrant use in one process
_guard = threading.Lock()


@contextmanager
def folder_lock(directory: str | Path, purpose: str = "run") -> Iterator[Path]:
    """Hold the exclusive lock of `directory` (created if missing) for the `with` block;
    yields the folder. purpose: what the holder does, shown to a second writer."""
    directory = Path(directory)
    key = _key(directory)
    with _guard:
        if key in _held:
            _held[key] += 1
            reentered = True
        else:
            reentered = False
    if reentered:
        try:
            yield directory
        finally:
            with _guard:
                _held[key] -= 1
        return
    fd = _acquire(directory, purpose)
    with _guard:
        _held[key] = 1
    try:
        yield directory
    finally:
        with _guard:
            del _held[key]
        os.close(fd)  # releases the flock


def holder(directory: str | Path) -> str | None:
    """What the .lock file says about its last holder ("pid 123 (run)"), or None."""
    try:
        text = (Path(directory) / LOCK_NAME).read_text().split()
    except (OSError, UnicodeDecodeError):
        return None
    if not text:
        return None
    return f"pid {text[0]}" + (f" ({' '.join(text[1:])})" if len(text) > 1 else "")


def _key(directory: Path) -> str:
    return os.path.realpath(directory)


def _acquire(directory: Path, purpose: str) -> int:
    path = directory / LOCK_NAME
    try:
        directory.mkdir(parents=True, exist_ok=True)
        fd = _open(path)
    except OSError as exc:
        raise ResultsError(f"cannot use {directory} as a result folder: {_why(exc)}; "
                           "choose another folder (--out DIR)") from exc
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        os.close(fd)
        if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            raise ResultsError(f"cannot lock {path}: {_why(exc)}") from exc
        who = holder(directory) or "unknown pid"
        raise ResultsError(
            f"{directory} is in use by another ilc-pin process ({who}): one folder has one "
            "writer at a time. Wait for it to finish or stop it, or write to another "
            "folder with --out DIR") from None
    try:
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()} {purpose}\n".encode())
    except OSError:
        pass  # read-only or full: the flock alone is the lock; the pid is only a courtesy
    return fd


def _open(path: Path) -> int:
    """The lock file's descriptor, never through a link (the pid is written into it, so a
    link to another file would truncate that file): a link or a non-regular file at
    DIR/.lock is a ResultsError."""
    safe_fs.refuse_link(path, "lock")
    flags = os.O_CLOEXEC | os.O_NOFOLLOW | os.O_NONBLOCK  # NONBLOCK: a FIFO made meanwhile
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | flags, 0o644)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise safe_fs.link_error(path, "lock") from None
        # A read-only folder that already has its .lock can still be locked (flock works
        # on a read-only descriptor), so e.g. a resume with nothing to do can succeed.
        if exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM) and path.is_file():
            fd = os.open(path, os.O_RDONLY | flags)
        else:
            raise
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise ResultsError(f"cannot lock {safe_fs.shown(path)}: it is not a regular file; "
                           "remove it (ilc-pin makes a new one)")
    return fd


def _why(exc: OSError) -> str:
    reasons = {errno.EROFS: "the file system is read-only", errno.EACCES: "permission denied",
               errno.EPERM: "permission denied", errno.ENOSPC: "the disk is full",
               errno.ENOTDIR: "a part of the path is a file, not a folder"}
    return reasons.get(exc.errno or 0, exc.strerror or str(exc))
