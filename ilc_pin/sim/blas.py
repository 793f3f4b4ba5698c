"""BLAS threads around trials: one, so no idle BLAS thread spins while a trial runs.

OpenBLAS starts worker threads for the larger matrix products around a trial (the feedback
signal, the reference times a gain, N x 2m by 2m x nv) and after each product they
busy-wait for more work, while the trial itself (the compiled loop, or the Python loop of
small products that never use them) needs none: the process then burns up to twice the CPU
time for the same wall time. `single_thread()` limits every BLAS library to one thread
inside (threadpoolctl) and restores the previous limits on exit; updates (the lifted
solver's large solves) keep all threads.

Finding the BLAS libraries costs threadpoolctl about 10 ms (a scan of the loaded shared
objects), done once on first use; trials shorter than `MIN_SAMPLES` are not limited: their
products are too small for OpenBLAS to use threads at all, and short runs should not pay
for the scan.
"""

from __future__ import annotations

import contextlib
from typing import Any, Iterator

#: Trials of fewer samples run without the limit (see above).
MIN_SAMPLES = 1000

_controller: Any = None


def _get() -> Any:
    global _controller
    if _controller is None:
        from threadpoolctl import ThreadpoolController

        _controller = ThreadpoolController()
    return _controller


@contextlib.contextmanager
def single_thread() -> Iterator[None]:
    """Every BLAS library limited to one thread inside the block; restored afterwards."""
    with _get().limit(limits=1, user_api="blas"):
        yield


def around_trial(samples: int) -> contextlib.AbstractContextManager[None]:
    """The limit for a trial of `samples` samples: `single_thread()`, or nothing when the
    trial is shorter than MIN_SAMPLES."""
    return single_thread() if samples >= MIN_SAMPLES else contextlib.nullcontext()


def describe() -> str:
    """The loaded BLAS libraries and their thread counts, e.g. 'openblas 0.3.31: 2 threads'."""
    infos = _get().select(user_api="blas").info()
    return ", ".join(f"{i['internal_api']} {i.get('version')}: {i['num_threads']} threads"
                     for i in infos) or "no BLAS library loaded"
