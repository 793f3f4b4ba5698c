"""Writing, replacing and removing files without ever going through a symbolic link.

Everything ilc_pin writes lands inside a folder it owns (a result folder, a session, a
sweep, the cache). A link inside such a folder, left by a robot program or planted on
purpose, must never make ilc_pin truncate, overwrite or delete the file it points to. The
rules, used by every writer of the package:

- `root` is the folder the user named (`--out DIR`, `--session DIR`, the cache folder): it
  may itself be a link (the user's choice). Every folder *below* it on the way to a file is
  checked with `lstat` and must be a real folder, created here if missing; a link there is
  refused, so `DIR/trials -> /etc` never makes a write land in /etc.
- The file's own name (the last component) is never followed: a link there is refused
  (`refuse_link`), files are opened with `O_NOFOLLOW`, temporary files with `O_EXCL`, and a
  rename replaces a name, never what a link at that name points to.
- `remove` deletes a link itself (never its target), a file, or a real folder tree
  (`shutil.rmtree`, which does not follow links inside the tree).
- Only regular files are opened for writing: a FIFO or a device at a file's name is refused
  before `open`, which would otherwise block or write to the device.

A refusal is a `ResultsError` (exit 2 in the CLI) naming the link and what to do; nothing
is written or removed when it is raised.
"""

from __future__ import annotations

import errno
import os
import shutil
import stat
import tempfile
from pathlib import Path
from typing import IO, Any

from ilc_pin.errors import ResultsError

#: Open flags of a file written in place: never through a link at its name.
WRITE_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW | os.O_CLOEXEC
#: Longest path echoed in a message [characters]: a pasted 5,000-character path stays readable.
SHOWN = 240


def _umask() -> int:
    old = os.umask(0o022)  # the only way to read it; set back at once (at import, one thread)
    os.umask(old)
    return old


#: The mode of every file ilc_pin writes: rw for all, less the process's umask, as any
#: other tool (0644 with the usual umask 022).
FILE_MODE = 0o666 & ~_umask()


def shown(path: str | Path) -> str:
    """`path` as a message shows it: cut in the middle beyond SHOWN characters."""
    text = str(path)
    return text if len(text) <= SHOWN else text[:SHOWN // 2] + " ... " + text[-SHOWN // 2:]


def link_error(link: Path, action: str, path: Path | None = None) -> ResultsError:
    """The one-paragraph refusal of a link at `link` on the way to `path`."""
    try:
        target = f" (to {shown(os.readlink(link))})"
    except OSError:
        target = ""
    what = "" if path is None or path == link else f" on the way to {shown(path)}"
    return ResultsError(
        f"refusing to {action} {shown(path or link)}: {shown(link)} is a symbolic link"
        f"{target}{what}. ilc-pin never follows a link inside the folders it writes (it "
        "would read, overwrite or delete what the link points to), so nothing was touched. "
        f"Remove the link (rm {shown(link)}; a folder must be a real folder) and run again, "
        "or choose another folder")


def write_failure(path: str | Path, exc: OSError) -> str:
    """One paragraph on why `path` could not be written and what to do."""
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        why = "the disk is full (or the quota is used up); free some space or write elsewhere"
    elif exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
        why = ("the folder is not writable (read-only file system or no permission); "
               "write to another folder")
    else:
        why = exc.strerror or str(exc)
    return (f"cannot write {shown(path)}: {why}. Nothing was half-written: the files written "
            "before are unchanged")


def _mkdir(folder: Path, parents: bool) -> None:
    """mkdir; an OSError other than "exists" (read-only, full, no permission) is a
    ResultsError saying so."""
    try:
        if parents:
            folder.mkdir(parents=True, exist_ok=True)
        else:
            os.mkdir(folder)
    except FileExistsError:
        if parents:
            raise ResultsError(f"cannot write into {shown(folder)}: it exists and is not a "
                               "folder; choose another folder") from None
    except OSError as exc:
        raise ResultsError(write_failure(folder, exc)) from exc


def _below(root: Path, path: Path) -> list[Path]:
    """The components of path strictly below root, outermost first ([] if path is root or
    not inside root: then only its own name is checked by the callers)."""
    try:
        rel = Path(os.path.abspath(path)).relative_to(os.path.abspath(root))
    except ValueError:
        return []
    out, here = [], Path(root)
    for part in rel.parts:
        here = here / part
        out.append(here)
    return out


def folders(root: str | Path, folder: str | Path, create: bool = True,
            action: str = "write into") -> Path:
    """Make sure `folder` is a real folder below `root`: every component below root is a
    folder, not a link (lstat), created if missing (with create). ResultsError otherwise.
    Returns folder."""
    root, folder = Path(root), Path(folder)
    if create and not root.is_dir():
        _mkdir(root, parents=True)
    for part in _below(root, folder):
        try:
            st = os.lstat(part)
        except FileNotFoundError:
            if not create:
                return folder
            _mkdir(part, parents=False)  # one made meanwhile is checked like any other
            st = os.lstat(part)
        if stat.S_ISLNK(st.st_mode):
            raise link_error(part, action, folder)
        if not stat.S_ISDIR(st.st_mode):
            raise ResultsError(f"cannot {action} {shown(folder)}: {shown(part)} is a file, "
                               "not a folder; remove it or choose another folder")
    return folder


def refuse_link(path: str | Path, action: str = "write") -> None:
    """ResultsError if `path` is a symbolic link, or exists and is neither a regular file
    nor a folder (a FIFO, a socket, a device)."""
    path = Path(path)
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    if stat.S_ISLNK(st.st_mode):
        raise link_error(path, action)
    if not (stat.S_ISREG(st.st_mode) or stat.S_ISDIR(st.st_mode)):
        raise ResultsError(f"refusing to {action} {shown(path)}: it is not a regular file "
                           "(a FIFO, socket or device); remove it or choose another folder")


def check_path(path: str | Path, root: str | Path | None = None, action: str = "write",
               create: bool = True) -> Path:
    """The checks before writing `path`: its folders below `root` (default: its own folder)
    are real folders (made with create) and its name is not a link; returns path."""
    path = Path(path)
    folders(path.parent if root is None else root, path.parent, create, action)
    refuse_link(path, action)
    return path


def open_write(path: str | Path, root: str | Path | None = None, mode: str = "wb",
               **kwargs: Any) -> IO[Any]:
    """Open `path` for writing in place (created or truncated), never through a link:
    the checks of `check_path`, then `O_NOFOLLOW` (a link made meanwhile fails to open)."""
    path = check_path(path, root)
    try:
        fd = os.open(path, WRITE_FLAGS, 0o666)  # the umask applies
    except OSError:
        if os.path.islink(path):
            raise link_error(path, "write") from None
        raise
    return os.fdopen(fd, mode, **kwargs)


def temporary_beside(path: str | Path, suffix: str = "", root: str | Path | None = None
                     ) -> tuple[int, str]:
    """A new temporary file `.NAME.XXXX<suffix>` beside `path` (mkstemp: O_EXCL, so never a
    link), after the checks of `check_path`; returns (fd, name)."""
    path = check_path(path, root)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    os.fchmod(fd, FILE_MODE)  # mkstemp makes it 0600; results are for sharing
    return fd, name


def write_bytes(path: str | Path, data: bytes, root: str | Path | None = None,
                fsync: bool = True) -> Path:
    """Write `data` to `path` atomically (temporary file, fsync, rename): a link at `path`
    is refused, never followed. OSError on a full disk or a read-only folder."""
    path = Path(path)
    fd, tmp = temporary_beside(path, "", root)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            if fsync:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def remove(path: str | Path, root: str | Path | None = None) -> bool:
    """Remove `path`: a link itself (never its target), a file, or a real folder and
    everything in it (links inside are removed as links). Its folders below `root` must be
    real folders (else ResultsError, nothing removed). False if nothing was there."""
    path = Path(path)
    folders(path.parent if root is None else root, path.parent, create=False, action="remove")
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return False
    if stat.S_ISDIR(st.st_mode):
        shutil.rmtree(path)
    else:
        os.unlink(path)
    return True


def is_link(path: str | Path) -> bool:
    """True if path itself is a symbolic link (lstat; False if it does not exist)."""
    return os.path.islink(path)


def links_below(root: str | Path, path: str | Path) -> Path | None:
    """The first link among the components of `path` below `root` (its own name
    included), or None: for refusing a file inside a result folder reached by a link."""
    for part in _below(Path(root), Path(path)):
        if os.path.islink(part):
            return part
    return None
