"""A compiled fast path for one trial of a torque-driven plant (rollout.cpp).

    u_k = c_k - K [q_k; v_k],  clipped to +-u_limit,  then one RK4 step of length dt of
    q_dot = v,  v_dot = aba(q, v, u - F v)           (F = damping, viscous friction)

The same per-sample loop as `TrialRunner._simulate` with `TorquePlant.step`, calling
Pinocchio's C++ ABA on the very `pin.Model` passed in. Compiled with g++ on first use (or by
`python -m ilc_pin.sim.fast`) into a per-user cache; if that is impossible, `available()` is
False, the reason is logged once per machine (`notice.py`), and callers keep the
Python path. Setting ILC_PIN_FAST=0
disables it.
"""

from __future__ import annotations

import logging
import os
from types import ModuleType
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ilc_pin.sim.fast.build import ROLLOUT, BuildError, build, import_built

log = logging.getLogger(__name__)

_module: ModuleType | None = None
_failure: str | None = None


class Rollout(NamedTuple):
    """One simulated trial. q: (N+1, nq) [rad]; v: (N+1, nv) [rad/s]; u: applied input
    (after saturation), (N, nv) [N m]; steps: inputs applied (N unless divergence stopped
    the loop; later rows of u are 0 and of q, v NaN); diverged: as
    `TrialRunner._simulate` returns it."""

    q: np.ndarray
    v: np.ndarray
    u: np.ndarray
    steps: int
    diverged: bool


def enabled() -> bool:
    """False when the environment says ILC_PIN_FAST=0 (forces the Python path)."""
    return os.environ.get("ILC_PIN_FAST", "1").strip().lower() not in ("0", "false", "no")


def available() -> bool:
    """True if the compiled rollout is built (building it now if needed) and loads."""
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
        module = import_built(ROLLOUT)
    except BuildError as exc:
        _failure = f"fast rollout unavailable, using the Python path: {exc}"
        from ilc_pin.sim.fast import notice

        if notice.shown():  # told once already (set-up or an earlier run): quietly
            log.info("%s", _failure)
        else:
            log.warning("%s (said once; `python -m ilc_pin.sim.fast` builds it)", _failure)
            notice.mark_shown()
        raise BuildError(_failure) from exc
    _module = module
    return module


def _array(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.float64)


def rollout(model: pin.Model, q0: np.ndarray, v0: np.ndarray, c: np.ndarray, K: np.ndarray,
            damping: np.ndarray, u_limit: np.ndarray | None, dt: float, state_limit: float,
            check_every: int, substeps: int = 1) -> Rollout:
    """Simulate one trial of N = len(c) samples from (q0, v0).

    c: (N, nv) [N m], the input part that does not depend on the state (u_ff + K_r r);
    K: (nv, 2 nv), the state gain; u_limit: (nv,) or None; dt [s]; a state with |q| or
    |v| >= state_limit (or non-finite), checked after samples k with k % check_every == 0,
    stops the loop and NaN-fills the remaining states; substeps: RK4 steps per sample
    (`TorquePlant.substeps`). Needs nq == nv.
    Raises BuildError if the compiled module is unavailable.
    """
    if model.nq != model.nv:
        raise ValueError(f"the fast rollout needs nq == nv, got nq={model.nq}, nv={model.nv}")
    module = _load()
    c = _array(c)
    N, nv = c.shape
    q = np.full((N + 1, model.nq), np.nan)
    v = np.full((N + 1, nv), np.nan)
    u = np.zeros((N, nv))
    limit = None if u_limit is None else _array(np.broadcast_to(u_limit, (nv,)))
    steps, diverged = module.rollout_into(
        model, _array(q0), _array(v0), c, _array(K), _array(damping), limit, float(dt),
        float(state_limit), int(check_every), q, v, u, int(substeps))
    return Rollout(q, v, u, int(steps), bool(diverged))


__all__ = ["BuildError", "Rollout", "available", "build", "enabled", "rollout"]
