"""`ilc-pin check CONFIG`: predict convergence before any trial (see `ilc_pin/check.py`)."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "check", help="predict whether learning converges, before any trial",
        description="Evaluate, along the reference and with the learner's model only, the "
        "paper's condition (11) for the configured operators and the lifted iteration "
        "matrix of the closed-loop linearization (spectral radius: asymptotic convergence; "
        "largest singular value: monotonic convergence), then print a verdict. Above "
        "--max-size the linear model's learning loop is iterated instead, O(N) per "
        "iteration, with no lifted matrix. Exit code 0: every phase is predicted to "
        "converge; 1: predicted to fail (diverge, or miss the tolerance within "
        "max_iterations); 4: no prediction possible (an update that is not linear in the "
        "error, such as gradient projection, or a phase after one that fails); 2: bad "
        "input.")
    p.add_argument("config", help="YAML experiment config")
    p.add_argument("--max-size", type=int, default=None,
                   help="largest N*nv for which the lifted matrices are formed "
                   "(default 3000); above it the prediction iterates in O(N)")
    p.set_defaults(func=cmd_check)


def cmd_check(args: argparse.Namespace) -> int:
    import numpy as np

    from ilc_pin.check import MAX_LIFTED, check, fmt
    from ilc_pin.config.sections import load_config
    from ilc_pin.experiment import build_experiment

    cfg = load_config(Path(args.config))
    exp = build_experiment(cfg)
    N, nv = cfg.time.N, exp.robot.nv
    print(f"{cfg.name}: {exp.robot.name} ({nv} joints), N = {N} samples; along the "
          "reference, learner's model only")
    results = check(exp, args.max_size or MAX_LIFTED)
    t = exp.runner.t
    for c in results:
        print(f"phase '{c.phase}': {c.updates or 'no updates'}")
        if c.rho_k is not None:
            k_max, bad = int(np.argmax(c.rho_k)), int(np.count_nonzero(c.rho_k >= 1.0))
            print(f"  condition (11) rho_k = ||I - L_k G_k Phi_k||: min {fmt(c.rho_k.min())}, "
                  f"max {fmt(c.rho_k.max())} (k = {k_max}, t = {t[k_max]:.3f} s); "
                  f"violated (>= 1) at {bad} of {N} samples"
                  + (f", first k = {int(np.argmax(c.rho_k >= 1.0))}" if bad else ""))
        elif c.updates:
            print("  condition (11): n/a (the update has no local gain L_k)")
        if c.spectral_radius is not None:
            print(f"  lifted iteration matrix T ({N * nv} x {N * nv}): spectral radius "
                  f"{fmt(c.spectral_radius)} (asymptotic: "
                  f"{'converges' if c.spectral_radius < 1 else 'does not converge'}), "
                  f"largest singular value {fmt(c.sigma_max)} (monotonic: "
                  f"{'yes' if c.sigma_max < 1 else 'no'})")
        if c.J_pred is not None:
            shown = ", ".join(f"{i}: {c.J_pred[i]:.3g}" for i in _milestones(len(c.J_pred)))
            print(f"  predicted J by iteration (linear model): {shown}")
        print(f"  verdict: {c.verdict}")
    return exit_code(results)


#: `ilc-pin check` exit codes (2 is every command's bad-input code).
PREDICTED_TO_CONVERGE, PREDICTED_TO_FAIL, NO_PREDICTION = 0, 1, 4


def exit_code(results: list) -> int:
    """1 if a phase is predicted to fail, else 4 if a phase with updates has no
    prediction, else 0."""
    if any(c.converges is False for c in results):
        return PREDICTED_TO_FAIL
    if any(c.converges is None and c.updates for c in results):
        return NO_PREDICTION
    return PREDICTED_TO_CONVERGE


def _milestones(n: int) -> list[int]:
    return sorted({i for i in (0, 1, 2, 5, 10, 20, 50, n - 1) if i < n})
