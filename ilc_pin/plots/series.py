"""What the figures show, as plain arrays: one function per figure, no matplotlib here.

Each function takes a `Run` (possibly unfinished: only its written trials are used) and
returns a frozen dataclass of time-major NumPy arrays, so tests can check that a figure's
data are the run's data without looking at pixels.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ilc_pin.errors import IlcError, ResultsError
from ilc_pin.store.results import Run
from ilc_pin.trial import MOTION_MARK

log = logging.getLogger(__name__)


# ---- what kind of run ----------------------------------------------------------------

def is_task_space(run: Run) -> bool:
    return (run.config.get("output") or {}).get("type", "joint") == "task"


def is_kinematic(run: Run) -> bool:
    """The kinematic plant (paper eq. 18) takes joint accelerations, not torques."""
    return (run.config.get("plant") or {}).get("type", "torque") == "kinematic"


def coordinate_labels(run: Run) -> tuple[list[str], str]:
    """Names and unit of the m output position coordinates: joints [rad] or task axes [m]."""
    m = run.trials[0].m
    if is_task_space(run):
        axes = (run.config.get("output") or {}).get("axes") or ["x", "y", "z"]
        return [f"p_{a}" for a in axes][:m], "m"
    return [f"joint {i + 1}" for i in range(m)], "rad"


def input_unit(run: Run) -> str:
    return "rad/s²" if is_kinematic(run) else "N m"


def require_trials(run: Run) -> None:
    if not run.trials:
        raise ResultsError(f"{run.directory} holds no finished trials yet; nothing to plot "
                           "(wait for trial 0 or rerun `ilc-pin run`)")


# ---- which iterations ----------------------------------------------------------------

def default_iterations(last: int) -> list[int]:
    """Every 5th trial plus the last, as the paper's Figure 3 (after 0, 5, 10, ... 25
    iterations); every trial or every 2nd for runs of up to 7 or 14 iterations, every
    10th, 15th, ... for runs over 30, so that a figure holds at most 8 curves."""
    step = 1 if last <= 7 else 2 if last <= 14 else 5 * math.ceil(last / 30)
    return sorted({*range(0, last + 1, step), last})


def parse_iterations(text: str) -> list[int | str]:
    """`--iterations 0,5,10,last` -> [0, 5, 10, "last"]; negative numbers count from the end."""
    out: list[int | str] = []
    for part in (p.strip() for p in text.split(",") if p.strip()):
        if part == "last":
            out.append(part)
            continue
        try:
            out.append(int(part))
        except ValueError:
            raise IlcError(f"--iterations: '{part}' is not an integer; give a comma-separated "
                           "list such as 0,5,10,last") from None
    if not out:
        raise IlcError("--iterations is empty; give a comma-separated list such as 0,5,last")
    return out


def select_iterations(run: Run, requested: Sequence[int | str] | None) -> list[int]:
    """The trial indices to draw (default `default_iterations`), checked against the run."""
    require_trials(run)
    last = len(run.trials) - 1
    if requested is None:
        return default_iterations(last)
    chosen = []
    for i in requested:
        k = last if i == "last" else int(i)
        k = k + last + 1 if k < 0 else k
        if not 0 <= k <= last:
            raise IlcError(f"iteration {i} is not in {run.directory}: it has trials 0..{last}")
        chosen.append(k)
    return sorted(set(chosen))


def key_trials(run: Run) -> list[tuple[str, int]]:
    """(label, index) of the first trial, the last trial of each phase, and the last trial."""
    require_trials(run)
    phases = [t.phase for t in run.trials]
    keys = [("first (trial 0)", 0)]
    if len(set(phases)) > 1:
        keys += [(f"end of {phases[k]} (trial {k})", k)
                 for k in range(len(phases) - 1) if phases[k] != phases[k + 1]]
    last = len(phases) - 1
    if last > 0:
        keys.append((f"last (trial {last})", last))
    return keys


# ---- J per iteration -----------------------------------------------------------------

def motion_marked(run: Run) -> list[int]:
    """The trials whose J is relative to a start found from the motion (measured trials
    read at a time found by matching the motion): their files' J_relative_to, else, for
    files written before it existed, summary.json's."""
    listed = run.summary.get("J_relative_to") if isinstance(run.summary, dict) else None
    listed = listed if isinstance(listed, list) else []
    marks = [t.J_relative_to if t.J_relative_to is not None
             else (listed[i] if i < len(listed) else None) for i, t in enumerate(run.trials)]
    return [i for i, mark in enumerate(marks) if mark == "motion"]


def motion_note(marked: Sequence[int], K: int) -> str:
    """What a figure says of J when trials `marked` of K are relative to a start found
    from the motion: "" (none), MOTION_MARK (all), else which trials."""
    if not marked:
        return ""
    if len(marked) == K:
        return MOTION_MARK
    return f"{MOTION_MARK} in trials {', '.join(map(str, marked))}"


@dataclass(frozen=True)
class CostSeries:
    """J per trial. iteration, J, diverged: shape (K,); J is NaN for a diverged trial.
    phases: contiguous (name, first, last) trial spans. motion: what is said of J when
    trials are relative to a start found from the motion (`motion_note`; "" if none);
    probe: shape (K,), True for the probe trials of model-free ILC (None: no trial is one).
    """

    name: str
    iteration: np.ndarray
    J: np.ndarray
    diverged: np.ndarray
    tolerance: float | None
    stop_reason: str
    status: str
    phases: list[tuple[str, int, int]]
    motion: str = ""
    probe: np.ndarray | None = None


def phase_spans(phases: Sequence[str]) -> list[tuple[str, int, int]]:
    spans: list[tuple[str, int, int]] = []
    for k, name in enumerate(phases):
        if spans and spans[-1][0] == name:
            spans[-1] = (name, spans[-1][1], k)
        else:
            spans.append((name, k, k))
    return spans


def stop_status(run: Run) -> tuple[str, str]:
    """(stop reason, one line saying how the run ended) for the figure text."""
    K = len(run.trials)
    reason = str(run.summary.get("stop_reason", "unknown"))
    if not run.summary:
        return reason, f"no summary.json: {K} finished trials shown"
    if reason in ("running", "interrupted"):
        return reason, f"{reason}: {K} finished trials shown"
    learning = [t for t in run.trials if t.purpose == "learning"]
    J, tol = learning[-1].J if learning else run.trials[-1].J, _tolerance(run.config)
    finite = [(t.J, t.index) for t in learning if np.isfinite(t.J)]
    best = f"best J = {min(finite)[0]:.3g} (trial {min(finite)[1]})" if finite else ""
    if reason == "converged" and np.isfinite(J):
        cost = f"J = {J:.3g}" + (f" < tolerance {tol:.3g}" if tol is not None else "")
    elif not np.isfinite(J):
        cost = f"J not finite in trial {K - 1}" + (f"; {best}" if best else "")
    else:
        cost = f"J = {J:.3g}, {best}"
    probes = K - len(learning)
    also = f" (and {probes} probe trials)" if probes else ""
    return reason, f"{reason} after {max(len(learning) - 1, 0)} iterations{also}: {cost}"


def _tolerance(config: dict[str, Any]) -> float | None:
    tol = (config.get("stop") or {}).get("tolerance")
    return None if tol is None else float(tol)


def cost_series(run: Run) -> CostSeries:
    require_trials(run)
    J = np.array([t.J if np.isfinite(t.J) else np.nan for t in run.trials])
    diverged = np.array([t.diverged or not np.isfinite(t.J) for t in run.trials])
    reason, status = stop_status(run)
    probe = np.array([t.purpose == "probe" for t in run.trials])
    return CostSeries(run.name, np.arange(len(J)), J, diverged, _tolerance(run.config), reason,
                      status, phase_spans([t.phase for t in run.trials]),
                      motion_note(motion_marked(run), len(J)), probe if probe.any() else None)


# ---- errors, joints, task path, manipulability ---------------------------------------

@dataclass(frozen=True)
class ErrorSeries:
    """Position error e1 = r1 - y1 of the chosen trials: t (N+1,) [s], e1 (k, N+1, m)."""

    t: np.ndarray
    iterations: list[int]
    e1: np.ndarray
    labels: list[str]
    unit: str
    diverged: list[bool]


def error_series(run: Run, iterations: Sequence[int | str] | None = None) -> ErrorSeries:
    chosen = select_iterations(run, iterations)
    trials = [run.trials[k] for k in chosen]
    m = trials[0].m
    labels, unit = coordinate_labels(run)
    return ErrorSeries(trials[0].t, chosen, np.stack([t.e[:, :m] for t in trials]), labels,
                       unit, [t.diverged for t in trials])


@dataclass(frozen=True)
class JointSeries:
    """Joint trajectories of the key trials: q (k, N+1, nq) [rad], v (k, N+1, nv) [rad/s];
    r: the joint reference (N+1, 2 nv) for joint-space runs, None for task-space runs."""

    t: np.ndarray
    labels: list[str]
    q: np.ndarray
    v: np.ndarray
    r: np.ndarray | None
    diverged: list[bool]


def joint_series(run: Run) -> JointSeries:
    keys = key_trials(run)
    trials = [run.trials[k] for _, k in keys]
    r = None if is_task_space(run) else trials[0].r
    labels = [label[:-1] + ", diverged)" if t.diverged else label
              for (label, _), t in zip(keys, trials)]
    return JointSeries(trials[0].t, labels,
                       np.stack([t.q for t in trials]), np.stack([t.v for t in trials]), r,
                       [t.diverged for t in trials])


@dataclass(frozen=True)
class PathSeries:
    """The output path in the task plane: p (k, N+1, 2) [m] per chosen trial, ref (N+1, 2)."""

    iterations: list[int]
    p: np.ndarray
    ref: np.ndarray
    labels: tuple[str, str]


def task_plane(run: Run) -> tuple[int, int]:
    """The two output coordinates spanning the plane: the circle reference's axes, else 0, 1."""
    ref = run.config.get("reference") or {}
    axes = ref.get("axes") if ref.get("type") == "circle" else None
    return (int(axes[0]), int(axes[1])) if axes else (0, 1)


def path_series(run: Run, iterations: Sequence[int | str] | None = None) -> PathSeries:
    chosen = select_iterations(run, iterations)
    if run.trials[0].m < 2:
        raise IlcError(f"{run.name}: a task path needs at least two output coordinates")
    a, b = task_plane(run)
    names, unit = coordinate_labels(run)
    return PathSeries(chosen, np.stack([run.trials[k].y[:, [a, b]] for k in chosen]),
                      run.trials[0].r[:, [a, b]], (f"{names[a]} [{unit}]", f"{names[b]} [{unit}]"))


@dataclass(frozen=True)
class ManipulabilitySeries:
    """w(q) = sqrt(det(J J^T)) over time, t (N+1,) [s], w (2, N+1) [unit] before and after
    the optimisation; integral: the paper's global measure, the time integral of w (2,)
    [unit s]. unit: m^m for m task coordinates in metres and revolute joints."""

    t: np.ndarray
    labels: list[str]
    w: np.ndarray
    integral: np.ndarray
    unit: str


def has_manipulability(run: Run) -> bool:
    return bool(run.trials) and "manipulability" in run.trials[0].extra


def before_after(run: Run) -> tuple[int, int]:
    """Trials before and after optimising: the end of the first phase (trial 0 if the run
    has one phase) and the last trial."""
    spans = phase_spans([t.phase for t in run.trials])
    return (spans[0][2] if len(spans) > 1 else 0), len(run.trials) - 1


def manipulability_series(run: Run) -> ManipulabilitySeries:
    require_trials(run)
    if not has_manipulability(run):
        raise IlcError(f"{run.name}: the trials hold no manipulability (a task-space run on a "
                       "redundant arm records it)")
    before, after = before_after(run)
    t = run.trials[0].t
    w = np.stack([run.trials[k].extra["manipulability"] for k in (before, after)])
    integral = np.sum(0.5 * (w[:, 1:] + w[:, :-1]) * np.diff(t), axis=1)
    m = run.trials[0].m
    unit = "m" + {1: "", 2: "²", 3: "³"}.get(m, f"^{m}")
    return ManipulabilitySeries(t, [f"before (trial {before})", f"after (trial {after})"], w,
                                integral, unit)


# ---- inputs --------------------------------------------------------------------------

@dataclass(frozen=True)
class InputSeries:
    """The inputs of one trial, held over [t_k, t_k+1): t (N+1,) [s]; u_ff, u_fb, u (N, nv)
    in `unit` (u is the applied input after saturation); limit (nv,) or None."""

    index: int
    t: np.ndarray
    u_ff: np.ndarray
    u_fb: np.ndarray
    u: np.ndarray
    saturated: bool
    limit: np.ndarray | None
    limit_source: str
    unit: str


def input_limit(run: Run, nv: int) -> tuple[np.ndarray | None, str]:
    """|u_i| <= limit from `saturation`, else the URDF effort limits (torque plants only);
    (None, "") when there is none or the robot cannot be loaded."""
    limit = (run.config.get("saturation") or {}).get("limit")
    if limit is not None and limit != "urdf":
        return np.broadcast_to(np.asarray(limit, float), (nv,)).copy(), "saturation"
    if is_kinematic(run) and limit is None:
        return None, ""  # URDF efforts are torques; this plant's input is an acceleration
    tau_max = urdf_effort_limits(run)
    if tau_max is None or len(tau_max) != nv:
        return None, ""
    return tau_max, "saturation (URDF effort)" if limit == "urdf" else "URDF effort limit"


def urdf_effort_limits(run: Run) -> np.ndarray | None:
    from ilc_pin.config.sections import RobotCfg
    from ilc_pin.model.build import build_robot

    try:
        robot = build_robot(RobotCfg.validate(run.config["robot"]))
    except (IlcError, KeyError, TypeError, ValueError, OSError) as exc:
        log.warning("%s: robot not loaded, no effort limits drawn: %s", run.name, exc)
        return None
    tau = np.asarray(robot.limits.tau_max, float)
    return tau if np.all(np.isfinite(tau) & (tau > 0) & (tau < 1e10)) else None


def input_series(run: Run, index: int | str = "last") -> InputSeries:
    trial = run.trials[select_iterations(run, [index])[0]]
    # after a divergence the simulation stopped: those inputs were never applied
    simulated = np.isfinite(trial.q[:-1]).all(axis=1)
    u_fb = np.where(simulated[:, None], trial.u_fb, np.nan)
    u = np.where(simulated[:, None], trial.u, np.nan)
    saturated = not np.allclose(u[simulated], (trial.u_ff + u_fb)[simulated])
    limit, source = input_limit(run, trial.u.shape[1])
    return InputSeries(trial.index, trial.t, trial.u_ff, u_fb, u, saturated, limit, source,
                       input_unit(run))
