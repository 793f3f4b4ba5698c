"""The compiled loops of the norm-optimal update (linearize.cpp): the RK4 step Jacobians
along a trial and the Riccati sweep (its trial-independent gains, and their application
to a trial's error).

The Python functions stay the reference and the fallback:
`ilc_pin.learning.linearization.Linearizer._rk4_jacobians` and
`ilc_pin.learning.norm_optimal.riccati_gains_python`, `riccati_apply_python`. Built like the rollout (on first use, or by
`python -m ilc_pin.sim.fast`, into the same cache); unavailable (no compiler, ILC_PIN_FAST=0)
means the Python path, with the reason logged once.
"""

from __future__ import annotations

import logging
import os
from types import ModuleType

import numpy as np
import pinocchio as pin

from ilc_pin.sim.fast import enabled
from ilc_pin.sim.fast.build import LINEARIZE, BuildError, import_built

log = logging.getLogger(__name__)

#: Threads for the Jacobians (samples are independent, each thread does its own share):
#: the CPUs this process may use, at most 4. Total CPU time stays that of one thread.
THREADS = max(1, min(4, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
                     else (os.cpu_count() or 1)))

_module: ModuleType | None = None
_failure: str | None = None


def available() -> bool:
    """True if enabled (ILC_PIN_FAST) and the module is built (building it now if needed)."""
    if not enabled():
        return False
    try:
        _load()
    except BuildError:
        return False
    return True


def _load() -> ModuleType:
    global _module, _failure
    if _module is not None:
        return _module
    if _failure is not None:
        raise BuildError(_failure)
    try:
        module = import_built(LINEARIZE)
    except BuildError as exc:
        _failure = f"compiled norm-optimal update unavailable, using the Python path: {exc}"
        from ilc_pin.sim.fast import notice

        # without a compiler the rollout's notice has said it already (once per machine)
        (log.info if notice.shown() else log.warning)("%s", _failure)
        raise BuildError(_failure) from exc
    _module = module
    return module


def _array(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.float64)


def step_jacobians(model: pin.Model, q: np.ndarray, v: np.ndarray, u: np.ndarray,
                   damping: np.ndarray, dt: float, substeps: int = 1,
                   threads: int = THREADS) -> tuple[np.ndarray, np.ndarray]:
    """d x_{k+1} / d x_k and d x_{k+1} / d u_k, shapes (N, 2nv, 2nv) and (N, 2nv, nv), of
    `substeps` RK4 steps of dt / substeps of v_dot = ABA(q, v, u - F v) from each (q_k, v_k)
    with u_k held; q, v, u: (N, nv). Needs nq == nv. threads: samples split over that many
    threads. Raises BuildError if the compiled module is unavailable."""
    if model.nq != model.nv:
        raise ValueError(f"the compiled Jacobians need nq == nv, got nq={model.nq}, "
                         f"nv={model.nv}")
    module = _load()
    u = _array(u)
    N, nv = u.shape
    A, B = np.empty((N, 2 * nv, 2 * nv)), np.empty((N, 2 * nv, nv))
    module.step_jacobians_into(model, _array(q), _array(v), u, _array(damping), float(dt),
                               int(substeps), int(threads), A, B)
    return A, B


def riccati_gains(A: np.ndarray, B: np.ndarray, C: np.ndarray, Q: np.ndarray,
                  R: np.ndarray, S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`norm_optimal.riccati_gains_python` compiled: (K, L), shapes (N, nv, nx) and
    (N, nv, nv), from A (N, nx, nx), B (N, nx, nv), C (N+1, ny, nx), Q (ny, ny), R, S
    (nv, nv). Raises BuildError if the module is unavailable."""
    module = _load()
    N, nx, nv = np.shape(B)
    K, L = np.empty((N, nv, nx)), np.empty((N, nv, nv))
    module.riccati_gains_into(*(_array(x) for x in (A, B, C, Q, R, S)), K, L)
    return K, L


def riccati_apply(A: np.ndarray, B: np.ndarray, C: np.ndarray, Q: np.ndarray, S: np.ndarray,
                  K: np.ndarray, L: np.ndarray, e: np.ndarray, u: np.ndarray) -> np.ndarray:
    """`norm_optimal.riccati_apply_python` compiled: du, shape (N, nv), from the
    linearization, Q, S, the gains (K, L) of `riccati_gains`, e = e_1..e_N (N, ny) and the
    current feedforward u (N, nv). Raises BuildError if the module is unavailable."""
    module = _load()
    du = np.empty(np.shape(u))
    module.riccati_apply_into(*(_array(x) for x in (A, B, C, Q, S, K, L, e, u)), du)
    return du


def riccati(A: np.ndarray, B: np.ndarray, C: np.ndarray, Q: np.ndarray, R: np.ndarray,
            S: np.ndarray, e: np.ndarray, u: np.ndarray) -> np.ndarray:
    """`norm_optimal.riccati_python` compiled (`riccati_gains`, then `riccati_apply`): du,
    shape (N, nv). Raises BuildError if the module is unavailable."""
    return riccati_apply(A, B, C, Q, S, *riccati_gains(A, B, C, Q, R, S), e, u)


def lq(A: np.ndarray, B: np.ndarray, c: np.ndarray, H: np.ndarray, h: np.ndarray,
       H_N: np.ndarray, h_N: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`lq.lq_python` compiled: (x_1..x_N (N, n), w (N, m)). Raises
    numpy.linalg.LinAlgError if a Qww is not positive definite, BuildError if the module
    is unavailable."""
    module = _load()
    N, n, m = np.shape(B)
    x, w = np.empty((N, n)), np.empty((N, m))
    try:
        module.lq_into(*(_array(v) for v in (A, B, c, H, h, H_N, h_N)), x, w)
    except ArithmeticError as exc:
        raise np.linalg.LinAlgError(str(exc)) from exc
    return x, w


def box_lq(A_cl: np.ndarray, BP: np.ndarray, K: np.ndarray, Pinv: np.ndarray,
           RS: np.ndarray, CQC: np.ndarray, su: np.ndarray, qx: np.ndarray,
           free: np.ndarray, chain: np.ndarray, f: np.ndarray, rate: bool,
           work: np.ndarray | None = None, start: int | None = None
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One step of the constrained update's active-set method, compiled
    (`active_set.ActiveSet.equality_qp_python` and `gradient` are the reference):
    (dx_1..dx_N (N, nx), a (N, nv), du (N, nv), g = d cost / d a (N, nv)) of the QP with
    the inputs a_kj = free_kj w_kj + chain_kj a_{k-1,j} + f_kj. A_cl (N, nx, nx), BP
    (N, nx, nv), K (N, nv, nx) with K_0 = 0, Pinv, RS (nv, nv), CQC (N+1, nx, nx), su
    (N, nv), qx (N, nx), free, chain, f (N, nv); rate: x_k carries a_{k-1}. work: the
    recursion's store, `box_lq_work(N, nx, nv, rate)`, kept between calls; start: with
    `work` from the last call, recompute only stages 0..start (every input of this call
    equal to the last call's after it); None: all. Raises numpy.linalg.LinAlgError if a
    Qww is not positive definite, BuildError if the module is unavailable."""
    module = _load()
    N, nx, nv = np.shape(BP)
    out = np.empty((4, N, max(nx, nv)))
    masks = np.stack([free, chain, f]).astype(np.float64)
    work = box_lq_work(N, nx, nv, rate) if work is None else work
    try:
        module.box_lq_into(*(_array(v) for v in (A_cl, BP, K, Pinv, RS, CQC, su, qx)),
                           masks, int(bool(rate)), N - 1 if start is None else int(start),
                           work, out)
    except ArithmeticError as exc:
        raise np.linalg.LinAlgError(str(exc)) from exc
    return out[0, :, :nx], out[1, :, :nv], out[2, :, :nv], out[3, :, :nv]


def box_lq_work(N: int, nx: int, nv: int, rate: bool) -> np.ndarray:
    """The store `box_lq` keeps its recursion in: N (m n + m + n n + n) floats, n = nx
    (+ nv with a rate bound), m = nv."""
    n, m = nx + (nv if rate else 0), nv
    return np.zeros(N * (m * n + m + n * n + n))


def lin_rollout(A: np.ndarray, B: np.ndarray, du: np.ndarray) -> np.ndarray:
    """`constrained_qp.rollout_python` compiled: dx_1..dx_N, shape (N, nx), of
    dx_{k+1} = A_k dx_k + B_k du_k from dx_0 = 0; A (N, nx, nx), B (N, nx, nv), du
    (N, nv). Raises BuildError if the module is unavailable."""
    module = _load()
    N, nx, _ = np.shape(B)
    dx = np.empty((N, nx))
    module.lin_rollout_into(_array(A), _array(B), _array(du), dx)
    return dx


def ipm_lq(A_cl: np.ndarray, BP: np.ndarray, Hxx: np.ndarray, Hwx: np.ndarray,
           Raa: np.ndarray, sig: np.ndarray, gx: np.ndarray, ga: np.ndarray, gp: np.ndarray,
           factor: bool, work: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The Newton step of the constrained update's interior-point method, compiled
    (`interior_point.newton_step_python` is the reference): (dx_1..dx_N (N, nx),
    a (N, nv)) minimising the LQ model of `interior_point.py`: dynamics A_cl (N, nx, nx),
    BP (N, nx, nv); the cost's blocks Hxx (N+1, nx, nx; the terminal last), Hwx
    (N, nv, nx), Raa (nv, nv); the barrier weights sig (2, N, nv) (on a_k; on
    a_k - a_{k-1}, sig[1, 0] unused); the linear terms gx (N+1, nx), ga, gp (N, nv).
    factor: recompute the recursion's gains into `work` (`ipm_lq_work`), else reuse the
    last call's (the same sig). Raises numpy.linalg.LinAlgError if a Qww is not positive
    definite, BuildError if the module is unavailable."""
    module = _load()
    N, nx, nv = np.shape(BP)
    dx, a = np.empty((N, nx)), np.empty((N, nv))
    try:
        module.ipm_lq_into(*(_array(v) for v in (A_cl, BP, Hxx, Hwx, Raa, sig, gx, ga, gp)),
                           int(bool(factor)), work, dx, a)
    except ArithmeticError as exc:
        raise np.linalg.LinAlgError(str(exc)) from exc
    return dx, a


def ipm_lq_work(N: int, nx: int, nv: int) -> np.ndarray:
    """The store of `ipm_lq`'s gains: N (2 nv nx + 2 nv^2) floats."""
    return np.zeros(N * (2 * nv * nx + 2 * nv * nv))
