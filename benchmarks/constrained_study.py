"""Constrained norm-optimal ILC against unconstrained ILC whose command the safety gate
clips, on limits the motion needs more than.

Case "effort": configs/robot/panda_torque_circle.yaml (Pinocchio plant, N = 2000). The
unconstrained law is run first; the effort bounds of joints 2 and 4 are then set to 70 %
of the peak applied torque it learns (the other joints keep the URDF's). Case "rate":
configs/robot/panda_mujoco_torque.yaml (MuJoCo plant with joint friction the learner does
not know), the rate bound of every joint at 70 % of the peak torque rate the unconstrained
law learns.

Two learners per case, 10 updates each from the same trial 0 (feedback only, which the
learner does not command and which breaks the bound already):
- constrained: `law: norm_optimal` with `constraints` (effort, or rate) = those bounds;
- clip: the unconstrained law, each next command through the safety gate of `ilc-pin step`
  with `--clip` (session/safety.py: clip the change, limit the rate, halve the update until
  the predicted trial is within the limits, refuse if even the last command is not), its
  effort limit applied to the applied input u, as the constraint's is (the gate itself
  adds the gravity the robot compensates; here the bound is on the command without it).

Reported per learner: J per trial, the largest excess of the applied input u (or its rate)
over the bound in the learned trials 1.. (goal: none), the best J, and the time of each
update beside one trial's.

For the constrained learner also: where each trial's largest excess sits (joint, sample,
joint velocity) and the rates of the feedforward and of the feedback there.
--feedforward-rate bounds the commanded feedforward's rate too (`feedforward_rate`);
--linearize last_trial linearizes along each trial.

    python benchmarks/constrained_study.py [--updates 10] [--case effort,rate]
        [--feedforward-rate] [--linearize prediction|last_trial]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ilc_pin.config.sections import parse_config
from ilc_pin.experiment import build_experiment
from ilc_pin.session.safety import SafetyGate
from ilc_pin.trial import Trial

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = {"effort": ROOT / "configs/robot/panda_torque_circle.yaml",
           "rate": ROOT / "configs/robot/panda_mujoco_torque.yaml"}


class InputGate(SafetyGate):
    """The safety gate with its effort taken as the applied input u of the predicted
    trial (the quantity `constraints.effort` bounds), not u plus gravity."""

    def effort(self, trial: Trial) -> np.ndarray:
        return np.asarray(trial.u, float)


def experiment(case: str, constraints: dict[str, Any] | None,
               safety: dict[str, Any] | None = None,
               linearize: str = "prediction", rehearse: bool = True):  # type: ignore[no-untyped-def]
    """The case's experiment with `constraints`; rehearse=False: without the constrained
    update's rehearsal on the learner's prediction (to time what it costs)."""
    data = yaml.safe_load(CONFIGS[case].read_text())
    if constraints is not None:
        data["learning"]["updates"][0]["constraints"] = constraints
        data["learning"]["updates"][0]["linearize"] = linearize
    if safety is not None:
        data["safety"] = safety
    return build_experiment(parse_config(data, CONFIGS[case].parent), rehearse=rehearse)


def learn(ex, updates: int, gate: SafetyGate | None = None) -> tuple[list[Trial], list[float], str]:  # type: ignore[no-untyped-def]
    """Trials 0..updates (fewer if the gate refuses), each update's time, and the end."""
    trials, times = [ex.runner.run(0, ex.loop.initial_u_ff())], []
    t0 = time.perf_counter()
    ex.runner.run(0, ex.loop.initial_u_ff())
    trial_time = time.perf_counter() - t0
    end = f"{updates} updates"
    for i in range(updates):
        last = trials[-1]
        start = time.perf_counter()
        u = ex.loop.next_input([last])[1]
        times.append(time.perf_counter() - start)
        if gate is not None:
            u, verdict = gate.gate(u, last, last.u_ff, clip=True)
            if u is None:
                end = f"refused after trial {i}: {verdict.line()}"
                break
        trials.append(ex.runner.run(i + 1, u))
    return trials, times + [trial_time], end


def peaks(trials: list[Trial], dt: float) -> tuple[np.ndarray, np.ndarray]:
    last = trials[-1]
    return np.abs(last.u).max(0), (np.abs(np.diff(last.u, axis=0)) / dt).max(0)


def excesses(trials: list[Trial], kind: str, bound: np.ndarray, dt: float) -> list[float]:
    """Per trial: the largest excess of |u| (or of |u_{k+1} - u_k| / dT) over the bound."""
    out = []
    for t in trials:
        x = np.abs(t.u) if kind == "effort" else np.abs(np.diff(t.u, axis=0)) / dt
        out.append(float((x - bound).max()))
    return out


def excess(trials: list[Trial], kind: str, bound: np.ndarray, dt: float) -> float:
    return max([0.0] + excesses(trials[1:], kind, bound, dt))


def where(trial: Trial, kind: str, bound: np.ndarray, dt: float) -> str:
    """The largest excess of a trial taken apart: joint, sample, velocity, and (rate case)
    the rates of its feedforward and feedback there."""
    x = np.abs(trial.u) if kind == "effort" else np.abs(np.diff(trial.u, axis=0)) / dt
    k, j = np.unravel_index(np.argmax(x - bound), x.shape)
    out = (f"{x[k, j] - bound[j]:.3g} at joint {j + 1}, sample {k}, v {trial.v[k, j]:.3g} "
           f"rad/s")
    if kind == "rate":
        ff, fb = (np.diff(s, axis=0)[k, j] / dt for s in (trial.u_ff, trial.u_fb))
        out += f", rate of u_ff {ff:.3g}, of u_fb {fb:.3g}, bound {bound[j]:.3g}"
    return out


def study(case: str, updates: int, feedforward_rate: bool = False,
          linearize: str = "prediction") -> None:
    free = experiment(case, None)
    dt = free.config.time.dt
    trials, *_ = learn(free, updates)
    u_peak, rate_peak = peaks(trials, dt)
    if case == "effort":
        bound = free.robot.limits.tau_max.copy()
        bound[[1, 3]] = 0.7 * u_peak[[1, 3]]
        constraints: dict[str, Any] = {"effort": bound.tolist()}
        safety = {"effort_max": bound.tolist()}
    else:
        bound = 0.7 * rate_peak
        constraints = {"effort": None, "rate": bound.tolist(),
                       "feedforward_rate": feedforward_rate}
        safety = {"rate_limit": bound.tolist()}
    unit = "N m" if case == "effort" else "N m/s"
    print(f"\n## case {case}: {CONFIGS[case].relative_to(ROOT)}")
    print(f"unconstrained learned peak: u {np.round(u_peak, 3).tolist()} N m, rate "
          f"{np.round(rate_peak, 1).tolist()} N m/s; bound ({unit}) {np.round(bound, 3).tolist()}")
    print(f"trial 0 (feedback only) excess: {excess([trials[0]] * 2, case, bound, dt):.4g} {unit}")
    rows = {}
    for name in ("constrained", "clip"):
        if name == "constrained":
            ex = experiment(case, constraints, linearize=linearize)
            trials, times, end = learn(ex, updates)
        else:
            ex = experiment(case, None, safety)
            trials, times, end = learn(ex, updates, InputGate(ex))
        rows[name] = (trials, times, end)
        J = [t.J for t in trials]
        print(f"\n### {name}: {end}")
        print("J per trial: " + ", ".join(f"{j:.3e}" for j in J))
        print(f"excess per trial [{unit}]: "
              + ", ".join(f"{x:.3g}" for x in excesses(trials, case, bound, dt)))
        if name == "constrained":
            for i, t in enumerate(trials[1:], 1):
                print(f"  trial {i}: excess {where(t, case, bound, dt)}")
        print(f"largest excess over the bound in trials 1..: "
              f"{excess(trials, case, bound, dt):.4g} {unit}; best J {min(J):.3e}")
        upd = times[:-1]
        if upd:
            print(f"update time: median {np.median(upd):.3f} s, max {max(upd):.3f} s; "
                  f"one trial {times[-1]:.3f} s (ratio {np.median(upd) / times[-1]:.1f})")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--updates", type=int, default=10)
    p.add_argument("--case", default="effort,rate")
    p.add_argument("--feedforward-rate", action="store_true")
    p.add_argument("--linearize", default="prediction")
    args = p.parse_args()
    for case in args.case.split(","):
        study(case, args.updates, args.feedforward_rate, args.linearize)


if __name__ == "__main__":
    main()
