"""The norm-optimal update against one trial: Panda, 1 kHz, T = 2 s (N = 2000).

configs/noilc/panda_circle_mismatch.yaml without its measurement noise (ideal conditions,
so the trial runs in the compiled loop). Times, interleaved in the same run: one trial
(the baseline: what the update is compared with); `linearize: last_trial` (exact) by the
compiled path (ilc_pin.sim.fast.linearize: linearization + Riccati sweep) and by the Python
path (the reference), each split into linearization and Riccati sweep; `linearize:
prediction`: its per-update cost (the affine sweep and forward pass on the precomputed
gains, compiled and numpy reference) and its one-off precomputation when the update is
built (the learner's predicted trial, its linearization and the gains sweep). Target:
per-update / trial <= 1.

    python benchmarks/norm_optimal_update.py [--repeats 7] [--threads N]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import numpy as np
import yaml

from ilc_pin.config.sections import parse_config
from ilc_pin.experiment import MODEL_UPDATES, build_experiment
from ilc_pin.sim.fast import linearize as fast_linearize
from ilc_pin.learning import linearization
from ilc_pin.learning.norm_optimal import (NormOptimal, predicted_trial, riccati_apply,
                                           riccati_apply_python, riccati_gains, riccati_python,
                                           solve_riccati)

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "configs" / "noilc" / "panda_circle_mismatch.yaml"


def seconds(f) -> float:  # type: ignore[no-untyped-def]
    start = time.perf_counter()
    f()
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--threads", type=int, default=fast_linearize.THREADS,
                        help="threads of the compiled Jacobian loop (default: "
                             f"{fast_linearize.THREADS}, the library's default here)")
    args = parser.parse_args()
    data = yaml.safe_load(CONFIG.read_text())
    data.pop("conditions")
    data["learning"]["updates"][0]["linearize"] = "last_trial"  # both modes are timed below
    exp = build_experiment(parse_config(data, CONFIG.parent, CONFIG.name))
    update = exp.loop.phases[0].updates[0]
    assert isinstance(update, NormOptimal)
    N, nv = len(exp.runner.t) - 1, exp.robot.nv
    trial = exp.runner.run(0, np.zeros((N, nv)))
    if not fast_linearize.available():
        print("compiled update unavailable (see the log): only the Python path is timed")
    fast = fast_linearize.available()
    lin_fast = linearization.Linearizer(update.learner)
    lin_py = linearization.Linearizer(update.learner, use_fast=False)
    if args.threads != fast_linearize.THREADS:
        step = fast_linearize.step_jacobians
        fast_linearize.step_jacobians = (  # type: ignore[assignment]
            lambda *a, **k: step(*a, **{**k, "threads": args.threads}))
    Q, R, S = update.Q, update.R, update.S
    e, u = trial.e[1:], trial.u_ff
    lin = lin_py(trial)
    gains = riccati_gains(lin, Q, R, S, use_fast=fast)
    state_limit = exp.config.stop.state_limit
    times: dict[str, list[float]] = {k: [] for k in (
        "trial", "fast: linearization", "fast: riccati", "python: linearization",
        "python: riccati", "prediction: apply", "prediction: apply (numpy)",
        "prediction: model trial", "prediction: linearization", "prediction: gains",
        f"prediction: {MODEL_UPDATES} model updates")}
    exact = NormOptimal(update.learner, Q, R, S)  # what learns on the model before it
    for i in range(args.repeats):
        times["trial"].append(seconds(lambda: exp.runner.run(i, trial.u_ff)))
        if fast:
            times["fast: linearization"].append(seconds(lambda: lin_fast(trial)))
            times["fast: riccati"].append(seconds(lambda: solve_riccati(lin, e, u, Q, R, S)))
            times["prediction: apply"].append(
                seconds(lambda: riccati_apply(lin, gains, e, u, Q, S)))
        times["python: linearization"].append(seconds(lambda: lin_py(trial)))
        times["python: riccati"].append(seconds(lambda: riccati_python(lin, e, u, Q, R, S)))
        times["prediction: apply (numpy)"].append(
            seconds(lambda: riccati_apply(lin, gains, e, u, Q, S, use_fast=False)))
        box: list = []
        times["prediction: model trial"].append(seconds(lambda: box.append(predicted_trial(
            update.learner, exp.runner, np.zeros((N, nv)), state_limit))))
        times["prediction: linearization"].append(seconds(lambda: box.append(
            (lin_fast if fast else lin_py)(box[0]))))
        times["prediction: gains"].append(seconds(lambda: riccati_gains(box[1], Q, R, S,
                                                                        use_fast=fast)))
        times[f"prediction: {MODEL_UPDATES} model updates"].append(seconds(
            lambda: predicted_trial(update.learner, exp.runner, np.zeros((N, nv)), state_limit,
                                    exact, MODEL_UPDATES)))
    med = {k: statistics.median(v) * 1e3 for k, v in times.items() if v}
    print(f"Panda, N = {N}, nx = {2 * nv}; load average {os.getloadavg()[0]:.2f}; medians of "
          f"{args.repeats}, interleaved; compiled Jacobians on {args.threads} thread(s)")
    print(f"{'':36s} {'[ms]':>8s} {'/ trial':>8s}")
    trial_ms = med["trial"]

    def row(name: str, ms: float, note: str = "") -> None:
        print(f"{name:36s} {ms:8.2f} {ms / trial_ms:8.3f}{note}")

    row("one trial (baseline)", trial_ms)
    for path in ("fast", "python"):
        if f"{path}: riccati" not in med:
            continue
        lin_ms, ric_ms = med[f"{path}: linearization"], med[f"{path}: riccati"]
        row(f"last_trial, {path} update", lin_ms + ric_ms)
        row("  linearization", lin_ms)
        row("  riccati sweep", ric_ms)
    if "prediction: apply" in med:
        row("prediction, per update (compiled)", med["prediction: apply"], "   (target <= 1)")
    row("prediction, per update (numpy)", med["prediction: apply (numpy)"])
    once = sum(med[f"prediction: {k}"] for k in ("model trial", "linearization", "gains"))
    row("prediction, once when built", once, "   (model_updates: 0)")
    for k in ("model trial", "linearization", "gains"):
        row(f"  {k}", med[f"prediction: {k}"])
    more = med[f"prediction: {MODEL_UPDATES} model updates"] - med["prediction: model trial"]
    row(f"  + {MODEL_UPDATES} updates on the model", more,
        f"   (the default, model_updates: {MODEL_UPDATES}: {once + more:.1f} ms in all)")

if __name__ == "__main__":
    main()
