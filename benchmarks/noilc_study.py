"""Norm-optimal ILC against the paper's laws, with and without model errors (issue 6).

    PYTHONPATH=. python benchmarks/noilc_study.py [--out runs/noilc_study]

Cases (configs/noilc/): Example 1B with an exact model; Example 1B with plant inertias
+20 % and measurement noise (std 1e-4 rad, 1e-3 rad/s); UR5 and Panda joint-space
circles with gravity, PD feedback and the same mismatch and noise. Laws: the paper's 1.a,
2.b, 1.a & 2.b, and norm-optimal ILC without and with a Q-filter (20 Hz, order 2).
Each run stops at J < 1e-4 or after 50 updates (or on divergence). Law 2.b uses the
paper's L on Example 1; on UR5 and Panda, L = [Kp, Kv], the PD gains (the paper's L also
has Lv = Kv). A first rule, Lv = 0.25 diag(M(q0)) / dT and Lp = 10 Lv, diverged on both:
its DC loop gain Lp / Kp is above 2.

Also measured: the issue's targets (J within 2 and 5 updates on the Example 1B configs,
run for 10 updates past the tolerance), the time of one norm-optimal update on Panda
with N = 2000, and a sweep of the weight R (the configs use R = 1e-7, picked from this
sweep on the exact Example 1B model). Writes OUT/table.md and prints it.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from ilc_pin.config.sections import Config, NormOptimalCfg, QFilterCfg, UpdateCfg, load_config  # noqa: E402
from ilc_pin.experiment import build_experiment  # noqa: E402
from ilc_pin.learning.base import Update  # noqa: E402
from ilc_pin.store.results import load_run  # noqa: E402
from ilc_pin.trial import Trial, tracking_cost  # noqa: E402

CASES = {
    "Ex. 1B, exact model": "ex1b_noilc.yaml",
    "Ex. 1B, inertia +20 %, noise": "ex1b_noilc_mismatch.yaml",
    "UR5 circle, inertia +20 %, noise": "ur5_circle_mismatch.yaml",
    "Panda circle, inertia +20 %, noise": "panda_circle_mismatch.yaml",
}
PAPER_L = [[500.0, 0.0, 50.0, 0.0], [0.0, 500.0, 0.0, 50.0]]
Q_FILTER = QFilterCfg(cutoff_hz=20.0, order=2)


class Timed(Update):
    """Wraps an update and records the seconds each `delta` takes."""

    def __init__(self, inner: Update, seconds: list[float]) -> None:
        self.inner, self.seconds = inner, seconds

    def delta(self, trial: Trial) -> np.ndarray:
        start = time.perf_counter()
        out = self.inner.delta(trial)
        self.seconds.append(time.perf_counter() - start)
        return out


def law_2b(cfg: Config) -> UpdateCfg:
    if cfg.robot.source.startswith("planar_2link"):
        return UpdateCfg(law=2, operator="b", L=PAPER_L)
    return UpdateCfg(law=2, operator="b", Lp=cfg.feedback.Kp, Lv=cfg.feedback.Kv)


def laws(cfg: Config) -> dict[str, tuple[list, QFilterCfg | None]]:
    law_1a = UpdateCfg(law=1, operator="a")
    norm_optimal = [u for u in cfg.learning.updates if isinstance(u, NormOptimalCfg)]
    return {"1.a": ([law_1a], None), "2.b": ([law_2b(cfg)], None),
            "1.a & 2.b": ([law_1a, law_2b(cfg)], None),
            "norm-optimal": (norm_optimal, None),
            "norm-optimal + Q-filter": (norm_optimal, Q_FILTER)}


def variant(cfg: Config, updates: list, q_filter: QFilterCfg | None, **stop) -> Config:
    learning = cfg.learning.replace(update={"updates": updates, "q_filter": q_filter})
    return cfg.replace(update={"learning": learning,
                                  "stop": cfg.stop.replace(update=stop)})


def run(cfg: Config, out: Path) -> tuple[dict, list[float]]:
    """Run a config into `out`; returns (summary, seconds per update incl. the Q-filter)."""
    exp = build_experiment(cfg)
    seconds: list[float] = []
    for phase in exp.loop.phases:
        phase.updates[:] = [Timed(u, seconds) for u in phase.updates]  # type: ignore[index]
    if exp.loop.q_filter is not None:
        inner = exp.loop.q_filter

        def timed_filter(u: np.ndarray) -> np.ndarray:
            start = time.perf_counter()
            y = inner(u)
            seconds[-1] += time.perf_counter() - start
            return y

        exp.loop.q_filter = timed_filter
    if out.exists():
        shutil.rmtree(out)
    summary = exp.loop.run(out, cfg.resolved())
    n_updates = max(len(exp.loop.phases[0].updates), 1)
    per_update = [sum(seconds[i:i + n_updates]) for i in range(0, len(seconds), n_updates)]
    return summary, per_update


def true_J(out: Path, cfg: Config) -> list[float]:
    """J of the true (noise-free) state of every trial of a finished run."""
    exp = build_experiment(cfg)
    result = []
    for t in load_run(out).trials:
        q, v = t.extra.get("q_true", t.q), t.extra.get("v_true", t.v)
        result.append(tracking_cost(t.t, t.r - exp.output.measure_all(q, v)))
    return result


def fmt(x: float | None) -> str:
    return "diverged" if x is None or not np.isfinite(x) else f"{x:.2e}"


def study_row(case: str, name: str, summary: dict, per_update: list[float], tol: float) -> str:
    J = summary["J"]
    reached = [i for i, j in enumerate(J) if j is not None and j < tol]
    if reached:
        result = f"**{reached[0]}** (J = {fmt(J[reached[0]])})"
    else:
        result = f"not reached; best J = {fmt(summary['best_J'])} (trial {summary['best_trial']})"
    ms = f"{1e3 * statistics.median(per_update):.3g}" if per_update else "—"
    return (f"| {case} | {name} | {fmt(J[0])} | {result} | {summary['stop_reason']} | "
            f"{ms} |")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(REPO / "runs" / "noilc_study"))
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    lines = ["# Norm-optimal ILC study (benchmarks/noilc_study.py)", "",
             "Updates (trial 0 has u_ff = 0) until J < 1e-4, at most 50; J = (1/T) ∫ ||e1||² dt "
             "of the *measured* error. Update time: median wall time of one update (with the "
             "Q-filter where used), on this machine.", "",
             "| Case | Law | J trial 0 | Updates to J < 1e-4 | Stop | Update [ms] |",
             "|---|---|---|---|---|---|"]
    for case, file in CASES.items():
        cfg = load_config(REPO / "configs" / "noilc" / file)
        for name, (updates, q_filter) in laws(cfg).items():
            tag = f"{cfg.name}__{name.replace(' ', '').replace('&', '+')}"
            summary, per_update = run(variant(cfg, updates, q_filter), out / tag)
            lines.append(study_row(case, name, summary, per_update, cfg.stop.tolerance))
            print(lines[-1], flush=True)
    lines += ["", *targets(out), "", *panda_timing(), "", *r_sweep(out), "",
              f"Total benchmark time: {time.perf_counter() - start:.0f} s."]
    (out / "table.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines[lines.index("## Targets (Example 1B configs)"):]))
    print(f"wrote {out / 'table.md'}")
    return 0


def targets(out: Path) -> list[str]:
    """The issue's targets on the two Example 1B configs: as configured (stop at J < 1e-4)
    and forced on for 10 updates (tolerance 1e-12), to show what happens past it."""
    lines = ["## Targets (Example 1B configs)", "",
             "Measured J per update; in brackets the true J (noise-free state) where it "
             "differs. 'As configured' stops at J < 1e-4; 'forced' runs 10 updates.", "",
             "| Config | run | J_0 | J_1 | J_2 | J_3 | J_4 | J_5 | J_6..J_10 |",
             "|---|---|---|---|---|---|---|---|---|"]
    verdicts = []
    for file in ("ex1b_noilc.yaml", "ex1b_noilc_mismatch.yaml"):
        base = load_config(REPO / "configs" / "noilc" / file)
        Js = {}
        for how, cfg in (("as configured", base),
                         ("forced", variant(base, list(base.learning.updates),
                                            base.learning.q_filter, tolerance=1e-12,
                                            max_iterations=10))):
            folder = out / f"target__{base.name}__{how.replace(' ', '_')}"
            summary, _ = run(cfg, folder)
            J, Jt = summary["J"], true_J(folder, cfg)
            Js[how] = J
            cells = [fmt(j) + ("" if abs(j - jt) < 1e-3 * j else f" ({jt:.2e})")
                     for j, jt in zip(J, Jt)] + ["—"] * 6
            later = J[6:]
            rises = [i + 6 for i, (a, b) in enumerate(zip(J[5:], J[6:])) if b > a]
            tail = (f"{min(later):.2e}..{max(later):.2e}"
                    + (f", rises at {_join(rises)}" if rises else "") if later else "—")
            lines.append(f"| `{file}` | {how} | " + " | ".join(cells[:6]) + f" | {tail} |")
        forced, configured = Js["forced"], Js["as configured"]
        if file == "ex1b_noilc.yaml":
            verdicts.append(f"- `{file}`: J_2 = {forced[2]:.2e} < 1e-5: "
                            f"{'met' if forced[2] < 1e-5 else 'NOT met'}.")
        else:
            rises = [i + 2 for i, (a, b) in enumerate(zip(forced[1:6], forced[2:6])) if b > a]
            mono = all(b <= a for a, b in zip(configured[1:], configured[2:]))
            verdicts.append(
                f"- `{file}`: J < 1e-4 after {next(i for i, j in enumerate(forced) if j < 1e-4)}"
                f" updates (J_5 = {forced[5]:.2e}): {'met' if forced[5] < 1e-4 else 'NOT met'}. "
                f"No increase after update 1 as configured ({len(configured) - 1} updates): "
                f"{'met' if mono else 'NOT met'}; forced through update 5: "
                + ("met." if not rises else f"NOT met, J rises at update {_join(rises)} "
                   "(measurement-noise floor, E ||n_q||^2 = 2e-8)."))
    return lines + [""] + verdicts


def _join(indices: list[int]) -> str:
    return ", ".join(str(i) for i in indices)


def panda_timing() -> list[str]:
    """Median time of one norm-optimal update (linearization + Riccati) on Panda, N = 2000."""
    cfg = load_config(REPO / "configs" / "noilc" / "panda_circle_mismatch.yaml")
    exp = build_experiment(cfg)
    trial = exp.runner.run(0, np.zeros((cfg.time.N, exp.robot.nv)))
    update = exp.loop.phases[0].updates[0]
    lin, solve = update.linearize, update.solve  # type: ignore[attr-defined]
    t_lin, t_all = [], []
    for _ in range(7):
        t0 = time.perf_counter()
        L = lin(trial)
        t1 = time.perf_counter()
        solve(L, trial.e[1:], trial.u_ff, update.Q, update.R, update.S)  # type: ignore
        t2 = time.perf_counter()
        t_lin.append(t1 - t0)
        t_all.append(t2 - t0)
    total = statistics.median(t_all)
    return ["## One norm-optimal update on Panda (N = 2000, 14 states)", "",
            f"Median of 7: {1e3 * total:.0f} ms in all, of which the linearization "
            f"(8000 ABA-derivative calls and the RK4 chain rule) "
            f"{1e3 * statistics.median(t_lin):.0f} ms and the Riccati recursion "
            f"{1e3 * (total - statistics.median(t_lin)):.0f} ms. Target: <= 500 ms: "
            f"{'met' if total <= 0.5 else 'NOT met'}."]


def r_sweep(out: Path) -> list[str]:
    """Measured J after 2 and 5 updates for R over decades (Q as in the configs)."""
    lines = ["## Sweep of the weight R (Q = diag(1 per position, 0.01 per velocity))", "",
             "| Config | R | J_1 | J_2 | J_5 |", "|---|---|---|---|---|"]
    for file in ("ex1b_noilc.yaml", "ex1b_noilc_mismatch.yaml", "ur5_circle_mismatch.yaml",
                 "panda_circle_mismatch.yaml"):
        cfg = load_config(REPO / "configs" / "noilc" / file)
        for R in (1e-5, 1e-6, 1e-7, 1e-8):
            upd = cfg.learning.updates[0].replace(update={"R": R})
            summary, _ = run(variant(cfg, [upd], None, tolerance=1e-12, max_iterations=5),
                             out / f"sweep__{cfg.name}__{R:g}")
            J = summary["J"] + [None] * 6
            lines.append(f"| `{file}` | {R:g} | {fmt(J[1])} | {fmt(J[2])} | {fmt(J[5])} |")
    return lines


if __name__ == "__main__":
    sys.exit(main())
