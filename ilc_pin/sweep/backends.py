"""Where sweep members run: a Dask cluster (a `LocalCluster` of worker processes on
127.0.0.1, or an existing scheduler) or, without Dask, local processes through
`concurrent.futures`. Both take the same plain-data tasks and give the same rows.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import multiprocessing
import os
from typing import Any, Callable, Iterable

from ilc_pin.errors import IlcError

log = logging.getLogger(__name__)

#: Events and transitions an in-process Dask scheduler keeps (members' results are on disk).
LOG_LENGTH = 50

CONNECT_TIMEOUT = 5.0  # [s] to reach a scheduler given by address
BACKENDS = ("auto", "dask", "processes")


class SweepError(IlcError):
    """A sweep cannot run: a bad sweep folder, an unreachable scheduler, no Dask."""


def have_dask() -> bool:
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
               else os.cpu_count() or 1)


class InlineBackend:
    """Members run one after another in this process (the library's default for
    `reproduce`; no start-up cost, no parallelism)."""

    name = "inline"
    local = False  # nothing to watch: the coordinator is the worker
    workers = 1

    def submit(self, fn: Callable[..., Any], *args: Any) -> cf.Future:
        future: cf.Future = cf.Future()
        try:
            future.set_result(fn(*args))
        except Exception as exc:  # noqa: BLE001 (delivered like a worker's failure)
            future.set_exception(exc)
        return future

    def running(self, futures: Iterable[Any]) -> int:
        return 0

    def close(self) -> None:
        pass

    def describe(self) -> str:
        return "this process"


class ProcessBackend:
    """Local worker processes (`concurrent.futures.ProcessPoolExecutor`, spawned)."""

    name = "processes"
    local = True

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self._start()

    def _start(self) -> None:
        self._pool = cf.ProcessPoolExecutor(self.workers,
                                            mp_context=multiprocessing.get_context("spawn"))

    def submit(self, fn: Callable[..., Any], *args: Any) -> cf.Future:
        try:
            return self._pool.submit(fn, *args)
        except cf.process.BrokenProcessPool:  # a worker died: start a fresh pool
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._start()
            return self._pool.submit(fn, *args)

    def running(self, futures: Iterable[Any]) -> int:
        # the pool marks one queued call more than it has workers as running
        return min(sum(f.running() for f in futures), self.workers)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)

    def describe(self) -> str:
        return f"{self.workers} local process{'es' if self.workers > 1 else ''}"


class DaskBackend:
    """A Dask client: of a new LocalCluster (workers processes, one thread each, on
    127.0.0.1, no dashboard) or of the scheduler at `address`."""

    name = "dask"

    def __init__(self, workers: int, address: str | None = None,
                 connect_timeout: float = CONNECT_TIMEOUT) -> None:
        import distributed

        if logging.getLogger().level > logging.DEBUG:  # --debug shows Dask's own logs
            logging.getLogger("distributed").setLevel(logging.ERROR)
        self._cluster = None
        self.local = address is None
        self.address = address
        if address is None:
            # the scheduler lives in this process: bound its logs, which otherwise grow with
            # every finished member (10000 events, 1000 transitions by default)
            import dask

            dask.config.set({"distributed.admin.log-length": LOG_LENGTH,
                             "distributed.admin.low-level-log-length": LOG_LENGTH})
            self._cluster = distributed.LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                dashboard_address=None, silence_logs=logging.CRITICAL,
                # its HTTP endpoint (health, metrics) on a free loopback port, not :8787
                scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
            self._client = distributed.Client(self._cluster, set_as_default=False)
        else:
            self._client = _connect(distributed, address, connect_timeout)
        self.workers = max(1, sum(self._client.nthreads().values()))

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:
        return self._client.submit(fn, *args, pure=False)

    def running(self, futures: Iterable[Any]) -> int:
        return min(sum(f.status == "pending" for f in futures), self.workers)

    def close(self) -> None:
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()

    def describe(self) -> str:
        where = f"scheduler {self.address}" if self.address else "a local Dask cluster"
        return f"{self.workers} Dask workers ({where})"


def _connect(distributed: Any, address: str, timeout: float) -> Any:
    if "://" not in address:
        raise SweepError(f"--scheduler {address!r}: expected an address like "
                         "tcp://HOST:8786 (as printed by `dask scheduler`)")
    try:
        client = distributed.Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise SweepError(
            f"cannot reach the Dask scheduler at {address} within {timeout:g} s ({exc}). "
            "Start one with `dask scheduler --host HOST --port PORT` and workers with "
            "`dask worker tcp://HOST:PORT`, or leave out --scheduler to run on this "
            "machine") from None
    try:
        client.wait_for_workers(1, timeout=timeout)
    except TimeoutError:
        client.close()
        raise SweepError(f"the Dask scheduler at {address} has no workers (waited "
                         f"{timeout:g} s); start some with `dask worker {address}`") from None
    return client


def make_backend(kind: str = "auto", workers: int | None = None,
                 scheduler: str | None = None) -> ProcessBackend | DaskBackend:
    """auto: Dask when installed, else local processes; --scheduler needs Dask."""
    if kind not in BACKENDS:
        raise SweepError(f"unknown backend {kind!r}; choose one of {', '.join(BACKENDS)}")
    n = workers or default_workers()
    if workers is not None and workers < 1:
        raise SweepError(f"--workers {workers}: need at least 1")
    if scheduler is not None and kind == "processes":
        raise SweepError("--scheduler needs the Dask backend; leave out --backend processes")
    if kind == "dask" or scheduler is not None or (kind == "auto" and have_dask()):
        if not have_dask():
            raise SweepError("the Dask backend needs Dask: pip install 'ilc_pin[dask]' "
                             "(or run with --backend processes)")
        return DaskBackend(n, scheduler)
    return ProcessBackend(n)
