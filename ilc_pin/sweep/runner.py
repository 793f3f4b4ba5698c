"""The sweep coordinator: submit members in bounded batches, collect rows as they finish,
write sweep.csv and sweep.json.

    OUT/sweep.json            what was swept (the file, the base config), counts, times
    OUT/sweep.csv             one row per member: its parameters, status, stop reason,
                              iterations, final and best J, wall time, error
    OUT/members/m0000/        a normal result folder (plot, view, --resume) + member.json

Only a window of 2 x workers members is in flight; rows are written by the workers into
their folders and sweep.csv is made from those files, so the coordinator's memory does not
grow with the number of members and a killed coordinator loses no finished member.

A re-run into the same folder continues the same sweep only (sweep.json must describe
it). It skips a member whose member.json says done and whose folder is intact
(`integrity.damage`: the same config, every file as its worker wrote it, the row agreeing
with summary.json); it runs again from scratch a member that failed or whose folder is
damaged (with a warning naming what was wrong; counted in sweep.json `redone`), and
resumes a member without member.json (killed while running). A member folder that is a
link or not a folder, or holds a link or a FIFO, refuses the sweep before anything runs
(`check_member_folder`): nothing is written, read or removed through it.
"""

from __future__ import annotations

import csv
import io
import json
import logging
import math
import os
import queue
import stat
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

from ilc_pin import safe_fs
from ilc_pin.errors import IlcError
from ilc_pin.store.results import atomic_write, write_json
from ilc_pin.sweep.backends import SweepError
from ilc_pin.sweep.integrity import damage
from ilc_pin.sweep.member import MEMBER_FILE, ROW_FIELDS, read_row, run_member
from ilc_pin.sweep.spec import Member, Sweep

log = logging.getLogger(__name__)

SWEEP_FILE = "sweep.json"
TABLE_FILE = "sweep.csv"
MAX_ATTEMPTS = 3  # a member whose worker process dies is retried, then marked failed


@dataclass
class SweepProgress:
    """What the coordinator reports after every change (for a progress bar)."""

    total: int
    done: int = 0
    failed: int = 0
    skipped: int = 0
    running: int = 0
    elapsed: float = 0.0
    last: tuple[Member, dict[str, Any]] | None = None
    finished_now: int = 0  # members finished in this run (for the ETA)
    unwritten: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Rows no member.json holds (a member that could not lock its folder)."""
    redone: dict[str, str] = field(default_factory=dict)
    """Members whose finished folder was damaged (name -> what was wrong): run again."""

    @property
    def remaining(self) -> int:
        return self.total - self.done - self.failed

    @property
    def eta(self) -> float | None:
        """Seconds left at this run's pace, or None before the first member finishes."""
        if not self.finished_now:
            return None
        return self.elapsed / self.finished_now * self.remaining


@dataclass(frozen=True)
class Task:
    """A member to run: what the worker needs (plain data) and where it writes."""

    key: str
    config: dict[str, Any]
    folder: Path
    member: Member
    attempts: int = 0


@dataclass
class _Window:
    """The members in flight; finished futures arrive on a queue (from done-callbacks,
    which Dask and concurrent.futures futures both have)."""

    backend: Any
    watch_pid: int | None
    futures: dict[Any, Task] = field(default_factory=dict)
    finished: queue.SimpleQueue = field(default_factory=queue.SimpleQueue)

    def submit(self, task: Task) -> None:
        # as one JSON string: a cluster that keeps task arguments keeps one object each
        future = self.backend.submit(run_member, json.dumps(task.config), str(task.folder),
                                     self.watch_pid)
        self.futures[future] = task
        future.add_done_callback(self.finished.put)

    def wait(self, timeout: float) -> list[Any]:
        """The futures finished since the last call (waits up to timeout for one)."""
        try:
            done = [self.finished.get(timeout=timeout)]
        except queue.Empty:
            return []
        while not self.finished.empty():
            done.append(self.finished.get())
        return [f for f in done if f in self.futures]


def run_tasks(tasks: Iterable[Task], backend: Any, progress: SweepProgress,
              on_progress: Callable[[SweepProgress], None] | None = None,
              window: int | None = None) -> None:
    """Run tasks on the backend, at most `window` in flight (default 2 x workers), and
    report each finished one. The rows live in the members' folders."""
    start = time.perf_counter()
    flight = _Window(backend, os.getpid() if backend.local else None)
    limit = window or 2 * backend.workers
    source: Iterator[Task] = iter(tasks)
    exhausted = False
    last_report = 0.0
    while True:
        while not exhausted and len(flight.futures) < limit:
            task = next(source, None)
            if task is None:
                exhausted = True
            else:
                flight.submit(task)
        if not flight.futures:
            break
        done = flight.wait(timeout=0.5)
        progress.running = backend.running([f for f in flight.futures if f not in done])
        progress.elapsed = time.perf_counter() - start
        for future in done:
            task = flight.futures.pop(future)
            row = _row(future, task, flight)
            if row is None:
                continue
            progress.finished_now += 1
            progress.failed += row.get("status") != "done"
            progress.done += row.get("status") == "done"
            if read_row(task.folder) is None:  # e.g. the folder was locked: keep the error
                progress.unwritten[task.member.name] = row
            if on_progress is not None:  # once per finished member
                progress.last = (task.member, row)
                on_progress(progress)
                progress.last = None
                last_report = time.perf_counter()
        if on_progress is not None and time.perf_counter() - last_report > 1.0:
            on_progress(progress)  # the bar's clock and ETA move on
            last_report = time.perf_counter()


def _row(future: Any, task: Task, flight: _Window) -> dict[str, Any] | None:
    """The member's row; None if it was resubmitted after its worker process died."""
    try:
        return dict(future.result())
    except Exception as exc:  # noqa: BLE001 (the worker process died, not the member)
        if task.attempts + 1 < MAX_ATTEMPTS:
            log.warning("member %s: worker lost (%s); retrying", task.member.name, exc)
            flight.submit(Task(task.key, task.config, task.folder, task.member,
                               task.attempts + 1))
            return None
        row = {"status": "failed", "error": f"worker process died {MAX_ATTEMPTS} times: "
               f"{type(exc).__name__}: {exc}"}
        write_json(task.folder / MEMBER_FILE, row)
        return row


# ---- a whole sweep ----------------------------------------------------------------

def member_folder(out: Path, member: Member) -> Path:
    return out / "members" / member.name


def run_sweep(sweep: Sweep, out: str | Path, backend: Any,
              on_progress: Callable[[SweepProgress], None] | None = None) -> dict[str, Any]:
    """Run every unfinished member of the sweep into out/members/; write sweep.csv and
    sweep.json; returns the sweep.json content."""
    out = Path(out)
    identity = claim_folder(sweep, out)
    progress = SweepProgress(total=sweep.size)
    for member in sweep.members():  # validate all first (streamed): bad input runs nothing
        sweep.member_config(member)
        check_member_folder(out, member_folder(out, member))
    started = time.time()
    info = identity | {"size": sweep.size, "columns": sweep.columns,
                       "random_columns": sweep.random_columns, "backend": backend.describe(),
                       "started": started, "finished": None, "status": "running"}
    write_json(out / SWEEP_FILE, info)
    try:
        run_tasks(_pending(sweep, out, progress), backend, progress, on_progress)
    finally:
        counts = write_table(sweep, out, progress.unwritten)
        info |= counts | {"finished": time.time(), "wall_time": round(time.time() - started, 3),
                          "redone": len(progress.redone)}
        info["status"] = "finished" if counts["not_run"] == 0 else "interrupted"
        write_json(out / SWEEP_FILE, info)
    return info


def _pending(sweep: Sweep, out: Path, progress: SweepProgress) -> Iterator[Task]:
    """Tasks for the members not done yet (an intact finished folder is skipped, an
    unfinished one resumed, a failed or damaged one redone from scratch)."""
    for member in sweep.members():
        folder = member_folder(out, member)
        config = sweep.member_config(member).resolved()
        # checked before the sweep started; a link made meanwhile still stops it here
        safe_fs.folders(out, folder, create=False, action="run the sweep member in")
        row = read_row(folder)
        if row is not None and row.get("status") == "done":
            problem = damage(folder, row, config)
            if problem is None:
                progress.done += 1
                progress.skipped += 1
                continue
            log.warning("member %s: its finished folder is damaged (%s); running it again",
                        member.name, _cut(problem))
            progress.redone[member.name] = _cut(problem)
        if row is not None:  # failed or damaged: start it again
            try:
                _remove(folder)
            except IlcError as exc:  # e.g. another process holds the folder: not ours now
                progress.failed += 1
                progress.unwritten[member.name] = {"status": "failed", "error": str(exc)}
                continue
        yield Task(member.name, config, folder, member)


def check_member_folder(out: Path, folder: Path) -> None:
    """A member folder must be absent or a real folder (as out/members) holding folders and
    regular files only: ilc_pin makes nothing else in a result folder, and a resume or a
    redo would write or delete through a link, or block reading a FIFO. `ResultsError`
    naming the entry otherwise (the sweep is refused before anything runs)."""
    action = "run the sweep member in"
    safe_fs.folders(out, folder, create=False, action=action)
    if not folder.is_dir():
        return
    for path, what in _odd_entries(folder):
        if what == "a link":
            raise safe_fs.link_error(path, action, folder)
        safe_fs.refuse_link(path, action)


def _odd_entries(folder: Path) -> Iterator[tuple[Path, str]]:
    """Entries under folder that are neither folders nor regular files (links not
    followed)."""
    for parent, dirs, files in os.walk(folder, onerror=None, followlinks=False):
        for name in dirs + files:
            path = Path(parent) / name
            try:
                mode = os.lstat(path).st_mode
            except OSError:
                continue
            if stat.S_ISLNK(mode):
                yield path, "a link"
            elif not (stat.S_ISDIR(mode) or stat.S_ISREG(mode)):
                yield path, "not a regular file"


def _remove(folder: Path) -> None:
    """Delete a failed member's files, unless a process still works in the folder (its
    lock). Links inside are removed themselves, never followed."""
    from ilc_pin.store.lock import folder_lock

    with folder_lock(folder, "sweep coordinator"):
        for child in folder.iterdir():
            if child.name == ".lock":
                continue
            try:
                safe_fs.remove(child, folder)  # a link goes itself, never what it points to
            except OSError as exc:
                raise SweepError(f"cannot clear {child} to run the member again "
                                 f"({exc.strerror or exc}); remove it yourself and run the "
                                 "sweep again") from None


def claim_folder(sweep: Sweep, out: Path, create: bool = True) -> dict[str, Any]:
    """Check that `out` can hold this sweep: new (created here unless `create` is False),
    empty, or holding this very sweep (a re-run continues it); returns the identity stored
    in sweep.json. Any other folder, or one that cannot be made (`/dev/null`, `/proc/x`),
    is a `SweepError`."""
    identity = {"name": sweep.name, "source": sweep.source,
                "sweep": {k: v for k, v in sweep.cfg.as_dict(mode="json").items()
                          if k != "max_members"},  # a larger budget is the same sweep
                "base": sweep.base}
    try:
        _claim(out, identity, create)
    except OSError as exc:
        raise SweepError(f"cannot use {_cut(str(out))} as the sweep folder "
                         f"({exc.strerror or exc}); choose another --out folder") from None
    return identity


def _claim(out: Path, identity: dict[str, Any], create: bool) -> None:
    """out is new, or holds this very sweep (a re-run continues it)."""
    if out.is_symlink() or (out.exists() and not out.is_dir()):
        raise SweepError(f"{_cut(str(out))} is {'a link' if out.is_symlink() else 'not a folder'}"
                         "; choose another --out folder for the sweep")
    path = out / SWEEP_FILE
    if not path.exists() and not path.is_symlink():
        if out.exists() and any(out.iterdir()):
            raise SweepError(f"{_cut(str(out))} is not empty and holds no {SWEEP_FILE}; "
                             "choose another --out folder for the sweep")
        if create:
            out.mkdir(parents=True, exist_ok=True)
        else:  # its nearest existing ancestor must be a folder (not /dev/null)
            ancestor = next(p for p in out.absolute().parents if p.exists())
            if not ancestor.is_dir():
                raise NotADirectoryError(20, "Not a directory")
        return
    stored = _read_sweep_json(path)
    changed = [k for k in ("sweep", "base") if stored.get(k) != identity[k]]
    if changed:
        raise SweepError(f"{_cut(str(out))} holds a different sweep (its "
                         f"{' and '.join(changed)} changed); a re-run continues only the same "
                         "sweep: choose another --out folder")
    members = out / "members"
    if members.is_symlink() or (members.exists() and not members.is_dir()):
        raise SweepError(f"{_cut(str(members))} is not a folder (or is a link); it must hold "
                         "the members' result folders: move it away, or choose another --out")


#: Largest sweep.json read back [bytes] (it holds the sweep file and its base config).
MAX_SWEEP_JSON = 64_000_000


def _read_sweep_json(path: Path) -> dict[str, Any]:
    fix = "remove the folder or choose another --out"
    try:
        if path.is_symlink() or not path.is_file():
            raise ValueError("it is not a regular file")
        if path.stat().st_size > MAX_SWEEP_JSON:
            raise ValueError(f"it is larger than {MAX_SWEEP_JSON / 1e6:.0f} MB")
        stored = json.loads(path.read_text())
    except (OSError, ValueError, RecursionError) as exc:
        raise SweepError(f"cannot read {_cut(str(path))}: {_cut(str(exc))}; {fix}") from None
    if not isinstance(stored, dict) or not isinstance(stored.get("sweep"), dict):
        what = ("a JSON object without its 'sweep' entry" if isinstance(stored, dict)
                else f"a JSON {type(stored).__name__}")
        raise SweepError(f"{_cut(str(path))} is not a sweep.json written by `ilc-pin sweep` "
                         f"(it holds {what}); {fix}")
    return stored


def _cut(text: str, limit: int = 200) -> str:
    return text if len(text) <= limit else text[:limit - 3] + "..."


def write_table(sweep: Sweep, out: Path,
                unwritten: dict[str, dict[str, Any]] | None = None) -> dict[str, int]:
    """Write sweep.csv from the members' folders (streamed, in member order, through a
    temporary file renamed over it) and the rows of `unwritten` members; returns the
    counts. A folder that cannot be written is a `ResultsError`."""
    counts = {"done": 0, "failed": 0, "converged": 0, "not_run": 0}

    def write(f: Any) -> None:
        text = io.TextIOWrapper(f, encoding="utf-8", newline="")
        _write_rows(sweep, out, text, counts, unwritten or {})
        text.flush()
        text.detach()  # atomic_write closes f itself
    atomic_write(out / TABLE_FILE, write, ".csv")
    return counts


def _write_rows(sweep: Sweep, out: Path, f: Any, counts: dict[str, int],
                unwritten: dict[str, dict[str, Any]]) -> None:
    writer = csv.writer(f)
    writer.writerow(["member", *sweep.columns, *ROW_FIELDS])
    for member in sweep.members():
        row = (unwritten.get(member.name) or read_row(member_folder(out, member))
               or {"status": "not_run"})
        status = str(row.get("status"))
        counts[status if status in counts else "not_run"] += 1
        counts["converged"] += bool(row.get("converged"))
        writer.writerow([member.name, *(_cell(member.columns[c]) for c in sweep.columns),
                         *(_cell(row.get(k)) for k in ROW_FIELDS)])


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    if isinstance(value, (list, dict)):
        from ilc_pin.config.overrides import format_value

        return format_value(value)
    return value
