"""Non-ideal conditions of the plant: measurement noise, initial-state error, disturbances.

The learner's model knows none of them; it sees only the measured signals:

    q_meas_k = q_k + n_q,k,   v_meas_k = v_k + n_v,k          (Gaussian, per sample)
    x_0 = x_0,nominal + offset + Gaussian                      (per trial)
    plant input u_k + d_k,  d_k = d_rep(t_k) + Gaussian        (repeating + non-repeating)

Every random draw comes from a generator seeded with (seed, trial index), so trial i sees
the same noise whether it runs in one go or after a resume.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ilc_pin.config.sections import ConditionsCfg
from ilc_pin.errors import ConfigError


@dataclass(frozen=True)
class TrialConditions:
    """One trial's draw: true initial state q0 (nq,), v0 (nv,); noise q_noise (N+1, nq),
    v_noise (N+1, nv) [rad, rad/s]; disturbance torque (N, nv) [N m]."""

    q0: np.ndarray
    v0: np.ndarray
    q_noise: np.ndarray
    v_noise: np.ndarray
    torque: np.ndarray


@dataclass(frozen=True)
class Conditions:
    """Standard deviations and offsets, each shape (nv,); d_repeating shape (N, nv)."""

    seed: int
    q_std: np.ndarray
    v_std: np.ndarray
    q0_offset: np.ndarray
    v0_offset: np.ndarray
    q0_std: np.ndarray
    v0_std: np.ndarray
    d_repeating: np.ndarray
    d_std: np.ndarray

    def for_trial(self, index: int, q0: np.ndarray, v0: np.ndarray) -> TrialConditions:
        """The draw for trial `index` around the nominal initial state (q0, v0)."""
        rng = np.random.default_rng([self.seed, index])
        N, nv = self.d_repeating.shape
        gauss = rng.standard_normal
        return TrialConditions(
            q0 + self.q0_offset + self.q0_std * gauss(nv),
            v0 + self.v0_offset + self.v0_std * gauss(nv),
            self.q_std * gauss((N + 1, nv)), self.v_std * gauss((N + 1, nv)),
            self.d_repeating + self.d_std * gauss((N, nv)))


def _per_joint(value: float | list[float] | None, n: int, path: str) -> np.ndarray:
    a = np.zeros(n) if value is None else np.asarray(value, float)
    if a.ndim == 0:
        return np.full(n, float(a))
    if a.shape != (n,):
        raise ConfigError(f"'{path}': expected one number or {n} values (one per joint), "
                          f"got {len(a)} ({value!r})")
    return a


def build_conditions(cfg: ConditionsCfg, nq: int, nv: int, t: np.ndarray) -> Conditions:
    """Conditions from the config section; t: the trial's time grid, shape (N+1,) [s]."""
    if nq != nv:
        raise ConfigError(f"'conditions': needs nq == nv (got nq = {nq}, nv = {nv})")
    noise = cfg.noise
    init = cfg.initial_error
    dist = cfg.disturbance
    rep = dist.repeating if dist else None
    d = np.zeros((len(t) - 1, nv))
    if rep is not None:
        d += _per_joint(rep.constant, nv, "conditions.disturbance.repeating.constant")
        amp = _per_joint(rep.amplitude, nv, "conditions.disturbance.repeating.amplitude")
        d += np.outer(np.sin(2 * np.pi * rep.frequency_hz * t[:-1] + rep.phase), amp)
    pre = "conditions."
    return Conditions(
        cfg.seed,
        _per_joint(noise and noise.q_std, nv, pre + "noise.q_std"),
        _per_joint(noise and noise.v_std, nv, pre + "noise.v_std"),
        _per_joint(init and init.q, nv, pre + "initial_error.q"),
        _per_joint(init and init.v, nv, pre + "initial_error.v"),
        _per_joint(init and init.q_std, nv, pre + "initial_error.q_std"),
        _per_joint(init and init.v_std, nv, pre + "initial_error.v_std"),
        d,
        _per_joint(dist.non_repeating.std if dist and dist.non_repeating else None, nv,
                   pre + "disturbance.non_repeating.std"))
