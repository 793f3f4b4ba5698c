"""Time per constrained norm-optimal update at N = 2000, by solver, beside one trial's time.

The two cases of benchmarks/constrained_study.py (N = 2000, 7 joints, 42 000 QP
variables): "effort", configs/robot/panda_torque_circle.yaml with the effort bounds of
joints 2 and 4 at 70 % of the peak the unconstrained law learns; "rate",
configs/robot/panda_mujoco_torque.yaml with every joint's rate bound at 70 % of the
unconstrained law's peak rate. The constrained learner (the default: the active-set
method, warm-started from the last update's active set; the interior-point method of
learning/interior_point.py, started from the last update's multipliers, where the
active-set method does not converge; PIQP where neither does) runs `--updates` updates;
on each of its trials the same update is also taken

- by PIQP alone (`active_set = interior_point = False`; its setup kept across updates, as
  the law does),
- by the law started cold (`warm_start = False`: the active-set method from the rows the
  unconstrained step violates, the interior-point method from unit multipliers),

each a separate update object on the same frozen linearization. Each update object has
rehearsed one update on the learner's own prediction of trial 0 when it was built
(`ConstrainedNormOptimal.rehearse`), so the law's first update starts warm from it; the
build time with and without the rehearsal is printed. Reported per update: the time of
each [s], which method solved it (a: active set, with its Riccati steps; i: interior
point, with its Newton iterations, + where polished to the exact minimiser; p: PIQP), the
largest |du - du_PIQP| [N m], the law's cost less PIQP's relative to the update's cost
decrease, and one trial's time (the median of 3 runs of the case's plant) with the ratio
update / trial.

    python benchmarks/constrained_update.py [--updates 5] [--case effort,rate] [--warmup 3]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from constrained_study import experiment, learn, peaks

from ilc_pin.trial import Trial


def timed(update, trial: Trial) -> tuple[np.ndarray, float, str]:  # type: ignore[no-untyped-def]
    """du, its time [s], and how it was solved ("-": no QP; a<steps>, i<iterations>[+], p)."""
    before, its = len(update.solved_by), len(update.iterations)
    start = time.perf_counter()
    du = update.delta(trial)
    took = time.perf_counter() - start
    how = []
    for by, steps in zip(update.solved_by[before:], update.steps[before:]):
        if by == "active set":
            how.append(f"a{steps}")
        elif by == "interior point":
            done = update._ip[1]
            how.append(f"i{update.iterations[its]}" + ("+" if done.polishing else ""))
            its += 1
        else:
            how.append("p")
    return du, took, ",".join(how) or "-"


def cost_gap(update, trial: Trial, du: np.ndarray, du_ref: np.ndarray) -> float:  # type: ignore[no-untyped-def]
    """(cost(du) - cost(du_ref)) / (cost(0) - cost(du_ref)) of the QP along `trial`."""
    from ilc_pin.learning import constrained_qp as cq

    lin, _, st, _ = update._qp
    vec = update._vectors(st, lin, trial)

    def cost(d: np.ndarray) -> float:
        z = cq.stack(d, cq.rollout(lin, d))
        return float(0.5 * z @ (st.P @ z) + vec.c @ z)

    ref = cost(du_ref)
    return (cost(du) - ref) / abs(cost(np.zeros_like(du)) - ref)


def trial_time(ex) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(3):
        start = time.perf_counter()
        ex.runner.run(0, ex.loop.initial_u_ff())
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def case(name: str, updates: int, warmup: int) -> None:
    free = experiment(name, None)
    dt = free.config.time.dt
    u_peak, rate_peak = peaks(learn(free, warmup)[0], dt)
    if name == "effort":
        bound = free.robot.limits.tau_max.copy()
        bound[[1, 3]] = 0.7 * u_peak[[1, 3]]
        constraints = {"effort": bound.tolist()}
    else:
        constraints = {"effort": None, "rate": (0.7 * rate_peak).tolist()}
    start = time.perf_counter()
    main_ex = experiment(name, constraints)
    t_build = time.perf_counter() - start
    start = time.perf_counter()
    experiment(name, constraints, rehearse=False)
    t_build_plain = time.perf_counter() - start
    piqp_ex, cold_ex = (experiment(name, constraints) for _ in range(2))
    law, piqp, cold = (e.loop.phases[0].updates[0] for e in (main_ex, piqp_ex, cold_ex))
    piqp.active_set = piqp.interior_point = False
    cold.warm_start = False
    t_trial = trial_time(main_ex)
    print(f"\n## case {name} (bounds learned from {warmup} unconstrained updates), "
          f"N = {main_ex.config.time.N}; one trial {t_trial:.3f} s")
    print(f"building the experiment: {t_build:.3f} s with the rehearsal on the learner's "
          f"prediction of trial 0 (solved by {law.rehearsed_by}), "
          f"{t_build_plain:.3f} s without: the rehearsal costs "
          f"{(t_build - t_build_plain) / t_trial:.1f} trials once, before trial 0")
    print("| update | law [s] | by | cold start [s] | by | PIQP [s] | "
          "max abs(du - du_PIQP) [N m] | cost gap | law / trial | PIQP / trial |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    trial = main_ex.runner.run(0, main_ex.loop.initial_u_ff())
    rows = []
    for i in range(updates):
        du, t_warm, warm_by = timed(law, trial)
        du_cold, t_cold, cold_by = timed(cold, trial)
        du_piqp, t_piqp, _ = timed(piqp, trial)
        err = max(np.abs(du - du_piqp).max(), np.abs(du_cold - du_piqp).max())
        gap = cost_gap(law, trial, du, du_piqp) if warm_by != "-" else 0.0
        rows.append((t_warm, t_cold, t_piqp))
        print(f"| {i + 1} | {t_warm:.3f} | {warm_by} | {t_cold:.3f} | {cold_by} | "
              f"{t_piqp:.3f} | {err:.1e} | {gap:.0e} | {t_warm / t_trial:.1f} | "
              f"{t_piqp / t_trial:.1f} |", flush=True)
        trial = main_ex.runner.run(i + 1, trial.u_ff + du)
    med = np.median(np.array(rows), axis=0)
    print(f"median: law {med[0]:.3f} s ({med[0] / t_trial:.1f} trials), cold start "
          f"{med[1]:.3f} s ({med[1] / t_trial:.1f}), PIQP {med[2]:.3f} s "
          f"({med[2] / t_trial:.1f}); J of the last trial {trial.J:.3e}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--updates", type=int, default=5)
    p.add_argument("--warmup", type=int, default=3)
    p.add_argument("--case", default="effort,rate")
    args = p.parse_args()
    for name in args.case.split(","):
        case(name, args.updates, args.warmup)


if __name__ == "__main__":
    main()
