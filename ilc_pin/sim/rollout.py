"""One simulated trial: run the plant over [0, T] with u = u_ff + u_fb and record everything.

Time grid t_k = k dT, k = 0..N. States and outputs have N + 1 samples, inputs N (u_k is held
over [t_k, t_{k+1})). Tracking error e = r - y, shape (N + 1, 2 m); its position part is e1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ilc_pin.model.outputs import JointOutput, OutputMap
from ilc_pin.sim import fast
from ilc_pin.sim.conditions import Conditions, TrialConditions
from ilc_pin.sim.feedback import Feedback, NoFeedback
from ilc_pin.sim.plant import Plant, TorquePlant
from ilc_pin.trial import Trial, make_trial

#: How many samples pass between two divergence checks inside a trial.
CHECK_EVERY = 16


@dataclass(frozen=True)
class TrialRunner:
    """Everything fixed across trials: plant, output map, feedback, reference, x0, limits.

    r: reference samples, shape (N+1, 2m); u_limit: |u_i| <= u_limit[i] or None;
    state_limit: |q|, |v| above this (or non-finite) counts as divergence;
    conditions: measurement noise, initial-state error, disturbances (None: ideal).
    use_fast: run the compiled loop (`ilc_pin.sim.fast`) when it applies (ideal conditions,
    linear joint feedback, torque plant) and is available; False (or the environment
    variable ILC_PIN_FAST=0) forces the Python loop, the reference.
    """

    plant: Plant
    output: OutputMap
    feedback: Feedback
    t: np.ndarray
    r: np.ndarray
    q0: np.ndarray
    v0: np.ndarray
    u_limit: np.ndarray | None = None
    state_limit: float = 1e3
    conditions: Conditions | None = None
    use_fast: bool = True
    input_gain: np.ndarray | None = None

    def run(self, index: int, u_ff: np.ndarray, phase: str = "tracking") -> Trial:
        """Simulate one trial with feedforward u_ff, shape (N, nv); returns its record.
        With an input_gain P the plant is driven by P u_ff (+ u_fb): the learned signal of a
        position channel is a joint offset, P the servo's stiffness (`channel.py`)."""
        N = len(self.t) - 1
        q = np.full((N + 1, len(self.q0)), np.nan)
        v = np.full((N + 1, len(self.v0)), np.nan)
        u_fb = np.zeros_like(u_ff)
        u_all = np.zeros_like(u_ff)
        drive = u_ff if self.input_gain is None else u_ff @ self.input_gain.T
        c = None if self.conditions is None else self.conditions.for_trial(
            index, self.q0, self.v0)
        with np.errstate(all="ignore"):
            diverged = self._simulate(drive, q, v, u_fb, u_all, c)
        qm, vm = (q, v) if c is None else (q + c.q_noise, v + c.v_noise)
        extra = {} if c is None else {"q_true": q, "v_true": v}
        return make_trial(index, self.t, qm, vm, u_ff.copy(), u_fb, u_all, self.r,
                          self.output, phase, diverged, extra)

    def _simulate(self, u_ff: np.ndarray, q: np.ndarray, v: np.ndarray, u_fb: np.ndarray,
                  u_all: np.ndarray, c: TrialConditions | None = None) -> bool:
        """The per-sample loop; fills the true q, v and u_fb, u in place; feedback sees the
        measured state; returns True on divergence."""
        law = self._linear_law() if c is None else None
        if law is not None and fast.available():
            return self._simulate_fast(*law, u_ff, q, v, u_fb, u_all)
        step, measure, fb, r = self.plant.step, self.output.measure, self.feedback, self.r
        lim = self.u_limit
        no_feedback = isinstance(fb, NoFeedback)
        qk, vk = (self.q0.copy(), self.v0.copy()) if c is None else (c.q0.copy(), c.v0.copy())
        q[0], v[0] = qk, vk
        for k in range(len(u_ff)):
            if no_feedback:
                u = u_ff[k]
            else:
                qm, vm = (qk, vk) if c is None else (qk + c.q_noise[k], vk + c.v_noise[k])
                ufb = fb(r[k] - measure(qm, vm), vm)
                u_fb[k] = ufb
                u = u_ff[k] + ufb
            if lim is not None:
                u = np.minimum(np.maximum(u, -lim), lim)
            u_all[k] = u
            qk, vk = step(qk, vk, u if c is None else u + c.torque[k])
            q[k + 1] = qk
            v[k + 1] = vk
            if k % CHECK_EVERY == 0 and not (np.abs(vk).max() < self.state_limit
                                             and np.abs(qk).max() < self.state_limit):
                q[k + 1:] = np.nan
                v[k + 1:] = np.nan
                return True
        return not (np.isfinite(q[-1]).all() and np.isfinite(v[-1]).all()
                    and np.abs(v).max() < self.state_limit)

    def _linear_law(self) -> tuple[np.ndarray, str] | None:
        """The feedback's (K, on) when the compiled loop applies: a torque plant with
        nq == nv and u_fb = K v, or u_fb = K e with e = r - [q; v] (joint output)."""
        if not (self.use_fast and fast.enabled() and isinstance(self.plant, TorquePlant)
                and self.plant.robot.nq == self.plant.robot.nv):
            return None
        law = self.feedback.linear()
        if law is None or (law[1] == "e" and not isinstance(self.output, JointOutput)):
            return None
        return law

    def _simulate_fast(self, K: np.ndarray, on: str, u_ff: np.ndarray, q: np.ndarray,
                       v: np.ndarray, u_fb: np.ndarray, u_all: np.ndarray) -> bool:
        """`_simulate` by the compiled loop, with u = c - K_x [q; v]; same outputs and
        divergence rule. u_fb is re-evaluated from the states by the law's own formula."""
        if on == "e":
            K_x, c = K, u_ff + self.r[:-1] @ K.T
        else:
            K_x, c = np.hstack([np.zeros_like(K), -K]), u_ff
        plant = self.plant
        assert isinstance(plant, TorquePlant)  # checked by _linear_law
        out = fast.rollout(plant.robot.model, self.q0, self.v0, c, K_x, plant.robot.damping,
                           self.u_limit, plant.dt, self.state_limit, CHECK_EVERY,
                           plant.substeps)
        q[:], v[:], u_all[:] = out.q, out.v, out.u
        if not isinstance(self.feedback, NoFeedback):
            n = out.steps
            signal = self.r[:n] - np.hstack([q[:n], v[:n]]) if on == "e" else v[:n]
            u_fb[:n] = signal @ K.T
        return out.diverged
