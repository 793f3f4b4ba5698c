"""The sweep coordinator: submit members in bounded batches, collect rows as they finish,
write sweep.csv and sweep.json.

    OUT/sweep.json            what was swept (the file, the base config), counts, times
    OUT/sweep.csv             one row per member: its parameters, status, stop reason,
                              iterations, final and best J, wall time, error
    OUT/members/m0000/        a normal result folder (plot, view, --resume) + member.json

Only a window of 2 x workers members is in flight; rows are written by the workers into
their folders and sweep.csv is made from those files, so the coordinator's memory does not
grow with the number of members and a killed coordinator loses no finished member: a
re-run skips members whose member.json says done and resumes the others.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import os
import queue
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

from ilc_pin.store.results import write_json
from ilc_pin.sweep.backends import SweepError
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
    identity = {"name": sweep.name, "source": sweep.source,
                "sweep": sweep.cfg.as_dict(mode="json"), "base": sweep.base}
    _claim(out, identity)
    progress = SweepProgress(total=sweep.size)
    for member in sweep.members():  # validate all first (streamed): bad input runs nothing
        sweep.member_config(member)
    started = time.time()
    info = identity | {"size": sweep.size, "columns": sweep.columns,
                       "random_columns": sweep.random_columns, "backend": backend.describe(),
                       "started": started, "finished": None, "status": "running"}
    write_json(out / SWEEP_FILE, info)
    try:
        run_tasks(_pending(sweep, out, progress), backend, progress, on_progress)
    finally:
        counts = write_table(sweep, out, progress.unwritten)
        info |= counts | {"finished": time.time(), "wall_time": round(time.time() - started, 3)}
        info["status"] = "finished" if counts["not_run"] == 0 else "interrupted"
        write_json(out / SWEEP_FILE, info)
    return info


def _pending(sweep: Sweep, out: Path, progress: SweepProgress) -> Iterator[Task]:
    """Tasks for the members not done yet (a finished folder is skipped, an unfinished one
    resumed, a failed one redone from scratch)."""
    for member in sweep.members():
        folder = member_folder(out, member)
        row = read_row(folder)
        if row is not None and row.get("status") == "done":
            progress.done += 1
            progress.skipped += 1
            continue
        if row is not None:  # failed before: start it again
            _remove(folder)
        config = sweep.member_config(member).resolved()
        yield Task(member.name, config, folder, member)


def _remove(folder: Path) -> None:
    """Delete a failed member's folder, unless a process still works in it (its lock)."""
    from ilc_pin.store.lock import folder_lock

    with folder_lock(folder, "sweep coordinator"):
        for child in folder.iterdir():
            if child.name != ".lock":
                shutil.rmtree(child) if child.is_dir() else child.unlink()


def _claim(out: Path, identity: dict[str, Any]) -> None:
    """out is new, or holds this very sweep (a re-run continues it)."""
    import json

    path = out / SWEEP_FILE
    if not path.exists():
        if out.exists() and any(out.iterdir()):
            raise SweepError(f"{out} is not empty and holds no {SWEEP_FILE}; choose another "
                             "--out folder for the sweep")
        out.mkdir(parents=True, exist_ok=True)
        return
    try:
        stored = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise SweepError(f"cannot read {path}: {exc}; remove the folder or choose another "
                         "--out") from None
    changed = [k for k in ("sweep", "base") if stored.get(k) != identity[k]]
    if changed:
        raise SweepError(f"{out} holds a different sweep (its {' and '.join(changed)} "
                         "changed); a re-run continues only the same sweep: choose another "
                         "--out folder")


def write_table(sweep: Sweep, out: Path,
                unwritten: dict[str, dict[str, Any]] | None = None) -> dict[str, int]:
    """Write sweep.csv from the members' folders (streamed, in member order) and the rows
    of `unwritten` members; returns the counts."""
    counts = {"done": 0, "failed": 0, "converged": 0, "not_run": 0}
    columns = ["member", *sweep.columns, *ROW_FIELDS]
    tmp = out / f".{TABLE_FILE}.tmp"
    with tmp.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        for member in sweep.members():
            row = (read_row(member_folder(out, member)) or (unwritten or {}).get(member.name)
                   or {"status": "not_run"})
            status = str(row.get("status"))
            counts[status if status in counts else "not_run"] += 1
            counts["converged"] += bool(row.get("converged"))
            writer.writerow([member.name, *(_cell(member.columns[c]) for c in sweep.columns),
                             *(_cell(row.get(k)) for k in ROW_FIELDS)])
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, out / TABLE_FILE)
    return counts


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    if isinstance(value, (list, dict)):
        from ilc_pin.config.overrides import format_value

        return format_value(value)
    return value
