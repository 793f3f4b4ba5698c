"""Convergence check before any trial, along the reference trajectory (`ilc-pin check`).

Predictions from the learner's model only (never the plant's), linearized along states
that follow the reference with the feedforward u* that makes the learner's closed loop
follow them (`reference_trial`: the reference in joint space, inverse kinematics in task
space, and for a redundant arm the joint path the learner's model itself learns to follow
it along):

1. The paper's condition (11): rho_k = ||I - L_k G(x_k) Phi(x_k)||_2 <= rho < 1 for all
   k, with L_k the sum of the phase's operator gains and Phi = dT B (section 5.1).
2. The lifted iteration matrix of the input error du = u_ff - u*, du^{i+1} = T du^i,

       T = Q_f (I - L_bar G_bar)

   G_bar: the closed-loop linearization along the reference, lifted (linearization.py);
   L_bar: the phase's updates lifted; Q_f: the lifted Q-filter (identity if none).
   rho(T) < 1 <=> the iteration converges asymptotically; ||T||_2 < 1 <=> ||du|| decreases
   monotonically. When rho(T) < 1 <= ||T||, du can grow a long way before it decays
   (law 2.a), so the check also follows the linear model from this task's initial error
   du^0 = u_ff^0 - u* (u*: the learner's inverse dynamics along the reference) and
   predicts J_0..J_n for the n = max_iterations updates the stop rule allows.

Above `max_lifted` (N nv, e.g. a 1 kHz, 2 s run of a 7-joint arm) no lifted matrix is
formed: the linear model's learning loop itself is iterated from du^0, each iteration in
O(N) (`iterate`: the linearization simulated forward for e = -G_bar du, each update
applied to e, a norm-optimal update by its Riccati recursion), giving J_0..J_n and the
same verdicts, without the spectral radius and norm. Updates that are not linear in the
error (gradient projection) give no prediction.

Verdict: "fails" if rho(T) > 1 or the predicted J exceeds the run's divergence rule
(J > J_factor J_0); "converges" if the predicted J falls below the tolerance within n
iterations (monotonically if ||T||_2 < 1); otherwise "too slow". A phase with a fixed
number of updates only has to not fail; the next phase starts from the predicted input
error where this one ends.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ilc_pin.experiment import Experiment
from ilc_pin.learning.base import ProbingUpdate, Update
from ilc_pin.learning.laws import LawUpdate
from ilc_pin.learning.linearization import Linearization, Linearizer
from ilc_pin.learning.norm_optimal import NormOptimal, riccati_apply, solve_riccati
from ilc_pin.model.outputs import JointOutput
from ilc_pin.trial import Trial, tracking_cost

#: Lifted matrices larger than this (N nv) are not formed by default.
MAX_LIFTED = 3000


@dataclass(frozen=True)
class PhaseCheck:
    """The predictions for one phase. rho_k: condition (11) per sample, shape (N,), or None
    when an update has no local gain L_k (norm-optimal); J_pred: predicted J_0..J_n of
    the phase; lifted numbers None when the lifted analysis was skipped."""

    phase: str
    updates: str
    rho_k: np.ndarray | None
    spectral_radius: float | None
    sigma_max: float | None
    J_pred: np.ndarray | None
    converges: bool | None
    verdict: str


def reference_states(exp: Experiment, newton_steps: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Joint states q (N+1, nq), v (N+1, nv) that follow the reference: r itself in joint
    space (joint angles made configurations); in task space by differential inverse
    kinematics from q0: q_k predicted from q_{k-1} + dT v_{k-1}, corrected by Newton steps
    q += J^+ (r1_k - p(q)), and the least-norm velocity v_k = J(q_k)^+ r2_k (J = the
    position rows of G)."""
    r, out = exp.runner.r, exp.output
    m = out.m
    robot = getattr(exp, "robot", None)
    if isinstance(out, JointOutput):  # joint angles -> configurations (continuous joints)
        return (r[:, :m].copy() if robot is None else robot.configuration(r[:, :m]),
                r[:, m:].copy())
    from ilc_pin.model.task import follow

    return follow(out, r, exp.runner.q0, exp.config.time.dt, newton_steps)


#: Exact norm-optimal updates at most, and the J below tolerance times this, with which
#: the learner's model finds the joint path a redundant arm follows the reference along.
FOLLOW_UPDATES, FOLLOW_J = 3, 0.1


def reference_trial(exp: Experiment) -> Trial:
    """A trial of the learner's model that follows the reference, with u_ff the
    feedforward that makes its closed loop follow it (the fixed point u* of learning).

    A task-space output with more joints than coordinates (a redundant arm) does not fix
    the joint path: the closed loop's null-space motion (the task PD's posture and joint
    damping terms) decides it, and it can lie far from the least-norm path (SO-100's wrist
    roll: 1.4 rad). There, with a norm-optimal update to learn with, the states are the
    learner's model's own trial after exact norm-optimal updates on itself from the first
    trial's feedforward (`followed_trial`), the path its learning converges to. Otherwise
    (`reference_states`): the learner's inverse dynamics along the states, minus what the
    feedback gives there (velocity damping, posture terms: not zero on the reference),
    through the input gain P: P u_k = M(q_k) a_k + n(q_k, v_k) - u_fb,k, a_k = (v_{k+1} -
    v_k) / dT."""
    out = exp.output
    if not isinstance(out, JointOutput) and exp.learner.nv > out.m:
        followed = followed_trial(exp)
        if followed is not None:
            return followed
    q, v = reference_states(exp)
    dt, robot = exp.config.time.dt, exp.robot
    a = np.diff(v, axis=0) / dt
    if exp.config.plant.type != "kinematic":
        tau = np.array([robot.M(qk) @ ak + robot.n(qk, vk) for qk, vk, ak in zip(q, v, a)])
    else:
        tau = a
    y = exp.output.measure_all(q, v)
    e = exp.runner.r - y
    u_fb = feedback_along(exp, q, v)
    P = exp.learner.input_gain
    u_ff = tau - u_fb if P is None else np.linalg.solve(P, (tau - u_fb).T).T
    lim = exp.runner.u_limit
    u = tau if lim is None else np.clip(tau, -lim, lim)
    return Trial(0, exp.runner.t, q, v, u_ff, u_fb, u, y, exp.runner.r, e, 0.0)


def feedback_along(exp: Experiment, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The learner's feedback u_fb,k at states q (N+1, nq), v (N+1, nv) of a trial that
    follows the reference, shape (N, nv)."""
    learner, r = exp.learner, exp.runner.r
    fb, out = learner.feedback, learner.output
    N = len(q) - 1
    if fb is None:
        return np.zeros((N, learner.nv))
    law = fb.linear()
    if law is not None:  # u_fb = K e or K v
        K, on = law
        return (r[:N] - out.measure_all(q[:N], v[:N]) if on == "e" else v[:N]) @ K.T
    rows = []
    for k in range(N):  # the output map first: the task PD reads its J and q
        rows.append(fb(r[k] - out.measure(q[k], v[k]), v[k]))
    return np.array(rows, float).reshape(N, learner.nv)


def followed_trial(exp: Experiment) -> Trial | None:
    """The learner's model's trial after up to FOLLOW_UPDATES exact norm-optimal updates
    on itself (the first norm-optimal update's weights, linearized along each model
    trial) from the first trial's feedforward, stopping below FOLLOW_J times the
    tolerance; None without a norm-optimal update, or if the model's learning fails."""
    from ilc_pin.errors import LinearizationError
    from ilc_pin.learning.prediction import model_runner

    found = [u for phase in exp.loop.phases for u in phase.updates if isinstance(u, NormOptimal)]
    if not found:
        return None
    learn = NormOptimal(exp.learner, found[0].Q, found[0].R, found[0].S, found[0].solver)
    stop = exp.config.stop
    model = model_runner(exp.learner, exp.runner, stop.state_limit)
    u_ff0 = exp.loop.u_ff0 if exp.loop.u_ff0 is not None else np.zeros(
        (exp.config.time.N, exp.learner.nv))
    try:
        with np.errstate(all="ignore"):
            trial = model.run(0, u_ff0)
            for i in range(FOLLOW_UPDATES):
                if trial.diverged or trial.J < FOLLOW_J * stop.tolerance:
                    break
                new = model.run(i + 1, trial.u_ff + learn.delta(trial))
                if new.diverged or not new.J < trial.J:
                    break
                trial = new
    except (LinearizationError, np.linalg.LinAlgError):
        return None
    return None if trial.diverged else trial


def local_gain(update: Update, trial: Trial) -> np.ndarray | None:
    """L_k of a paper law, shape (N, nv, 2m); None for updates without one."""
    if not isinstance(update, LawUpdate):
        return None
    L = update.operator.gains(trial)
    return L if L.ndim == 3 else np.broadcast_to(L, (trial.N,) + L.shape)


def lifted_update(update: Update, trial: Trial) -> np.ndarray:
    """L_bar with du = L_bar [e_0; ...; e_N] (the part linear in e), shape (N nv, (N+1) 2m)."""
    N, ny = trial.N, trial.e.shape[1]
    if isinstance(update, NormOptimal):
        L = update.lifted_gain(trial)
        return np.hstack([np.zeros((L.shape[0], ny)), L])
    if not isinstance(update, LawUpdate):
        raise TypeError(f"cannot lift {type(update).__name__}")
    P = (N + 1) * ny  # the law's signal is linear in e: apply it to every unit vector
    s = update.law.signal(np.eye(P).reshape(N + 1, ny * P)).reshape(N, ny, P)
    return np.einsum("kij,kjp->kip", local_gain(update, trial), s).reshape(-1, P)


def iteration_matrix(updates: list[Update], trial: Trial, lin: Linearization,
                     q_filter: Callable[[np.ndarray], np.ndarray] | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(T, G): T = Q_f (I - L_bar G), shape (N nv, N nv); G the lifted linearization with a
    zero block row for e_0 (no input reaches it), shape ((N+1) 2m, N nv)."""
    N, nv = trial.u_ff.shape
    G = np.vstack([np.zeros((trial.e.shape[1], N * nv)), lin.lifted()])
    T = np.eye(N * nv) - sum(lifted_update(u, trial) for u in updates) @ G
    if q_filter is not None:
        T = q_filter(T.reshape(N, nv, N * nv)).reshape(N * nv, N * nv)
    return T, G


def spectral_radius(T: np.ndarray, block: int) -> float:
    """rho(T). A causal T is block lower triangular: its eigenvalues are those of the
    diagonal blocks, computed per block (the full eigensolver is unreliable for the
    strongly non-normal T of a causal law)."""
    n = T.shape[0] // block
    B = T.reshape(n, block, n, block)
    upper = np.triu(np.ones((n, n), bool), 1)
    if not np.any(np.abs(B.transpose(0, 2, 1, 3)[upper]) > 1e-12 * np.abs(T).max()):
        diag = B[np.arange(n), :, np.arange(n), :]
        return float(np.abs(np.linalg.eigvals(diag)).max())
    return float(np.abs(np.linalg.eigvals(T)).max())


def predicted_J(T: np.ndarray, G: np.ndarray, du0: np.ndarray, t: np.ndarray,
                n: int) -> np.ndarray:
    """J_i, i = 0..n, of the linear model's prediction e^i = -G_bar T^i du^0 for the
    task's initial input error du^0 = u_ff^0 - u*, shape (n+1,)."""
    out, du = [], du0.ravel()
    for _ in range(n + 1):
        out.append(tracking_cost(t, -(G @ du).reshape(len(t), -1)))
        du = T @ du
        if not np.isfinite(du).all():
            break
    return np.array(out + [np.inf] * (n + 1 - len(out)))


def describe(update: Update) -> str:
    if isinstance(update, LawUpdate):
        return f"{update.law.name}.{update.operator.name}"
    return "norm-optimal" if isinstance(update, NormOptimal) else type(update).__name__


def condition_11(updates: list[Update], trial: Trial, exp: Experiment) -> np.ndarray | None:
    """rho_k = ||I - (sum_j L_k^j) G_k Phi_k||_2, shape (N,); None if an update has no L_k."""
    gains = [local_gain(u, trial) for u in updates]
    if not gains or any(g is None for g in gains):
        return None
    GPhi = exp.learner.GPhi_all(trial.q[:-1], trial.v[:-1])
    return np.linalg.norm(np.eye(exp.learner.nv) - sum(gains) @ GPhi, 2, axis=(1, 2))


def check(exp: Experiment, max_lifted: int = MAX_LIFTED) -> list[PhaseCheck]:
    """The predictions for every phase of the experiment (see the module docstring)."""
    trial = reference_trial(exp)
    P = exp.learner.input_gain
    command = (trial.u_ff if P is None else trial.u_ff @ P.T) + trial.u_fb
    lin = Linearizer(exp.learner).along(trial.q, trial.v, trial.u, command)
    stop = exp.config.stop
    u_ff0 = exp.loop.u_ff0 if exp.loop.u_ff0 is not None else np.zeros_like(trial.u_ff)
    du: np.ndarray | None = (u_ff0 - trial.u_ff).ravel()  # input error entering a phase
    lim = exp.runner.u_limit
    clipped = 0 if lim is None else int(np.count_nonzero(np.any(np.abs(command) > lim, axis=1)))
    budget, J_run0 = stop.max_iterations, None
    out = []
    for phase in exp.loop.phases:
        ups = list(phase.updates)
        tol = stop.tolerance if phase.iterations is None else None
        n = budget if tol is not None else min(phase.iterations, budget)
        rho = sig = J = converges = None
        if not ups:
            verdict = "no learning updates: nothing to converge"
            if tol is None:  # its trials still count against max_iterations
                budget -= n
        elif any(isinstance(u, ProbingUpdate) for u in ups):
            verdict = ("no prediction possible: model-free ILC measures its gradient on the "
                       "robot with probe trials and never uses the learner's model, so the "
                       "model cannot predict it; to see what the model expects, check the "
                       "same config with law: norm_optimal (or law: gradient)")
        elif not all(isinstance(u, (LawUpdate, NormOptimal)) for u in ups):
            verdict = ("no prediction possible: " + ", ".join(
                describe(u) for u in ups if not isinstance(u, (LawUpdate, NormOptimal)))
                + " is not a linear update of the error")
            du = None
        elif trial.u.size > max_lifted or any(map(constrained, ups)):  # O(N), no lifted T
            if du is not None:
                J, du_end = iterate(ups, trial, lin, du, n, exp.loop.q_filter, tol)
                J_run0 = J[0] if J_run0 is None else J_run0
                converges, verdict = _verdict_iterated(J, tol, stop.J_factor * max(
                    J_run0, stop.tolerance), trial.u.size, max_lifted,
                    any(map(constrained, ups)))
                if clipped and converges and tol is not None:
                    converges, verdict = False, _not_realizable(tol, clipped)
                if converges:
                    budget -= len(J) - 1
                du = du_end if converges else None
            else:
                verdict = "no prediction possible: the previous phase is not predicted to converge"
        else:
            T, G = iteration_matrix(ups, trial, lin, exp.loop.q_filter)
            rho, sig = spectral_radius(T, exp.learner.nv), float(np.linalg.norm(T, 2))
            if du is not None:
                J = predicted_J(T, G, du, trial.t, n)
                J_run0 = J[0] if J_run0 is None else J_run0
            converges, verdict = _verdict(rho, sig, J, tol, stop.J_factor * max(
                J_run0 or 0.0, stop.tolerance))
            if clipped and converges and tol is not None:
                converges, verdict = False, _not_realizable(tol, clipped)
            if du is not None and converges:  # where the next phase starts
                end = n if tol is None else int(np.flatnonzero(J < tol)[0])
                for _ in range(end):
                    du = T @ du
                budget -= end
            else:
                du = None
        out.append(PhaseCheck(phase.name, " & ".join(describe(u) for u in ups),
                              condition_11(ups, trial, exp), rho, sig, J, converges, verdict))
    return out


def _not_realizable(tol: float, clipped: int) -> str:
    return (f"does not reach J < {tol:g}: the reference needs more than the input limit at "
            f"{_count(clipped, 'sample')} (not realizable), where the error cannot vanish")


def response(lin: Linearization, du: np.ndarray) -> np.ndarray:
    """e = -G_bar du by simulating the linearization, O(N): e_0..e_N, shape (N+1, 2m)."""
    N, nx, _ = lin.B.shape
    e = np.zeros((N + 1, lin.C.shape[1]))
    x = np.zeros(nx)
    for k in range(N):
        x = lin.A[k] @ x + lin.B[k] @ du[k]
        e[k + 1] = -(lin.C[k + 1] @ x)
    return e


def linear_delta(update: Update, trial: Trial, lin: Linearization,
                 e: np.ndarray) -> np.ndarray:
    """The update's change of u_ff for error e (its part linear in e), O(N), (N, nv)."""
    if isinstance(update, NormOptimal):  # a frozen update keeps its own linearization
        zero = np.zeros_like(trial.u_ff)
        if update.gains is not None:
            return riccati_apply(update.frozen, update.gains, e[1:], zero,  # type: ignore[arg-type]
                                 update.Q, update.S)
        return solve_riccati(update.frozen or lin, e[1:], zero, update.Q, update.R, update.S)
    assert isinstance(update, LawUpdate)
    L = local_gain(update, trial)
    return np.einsum("kij,kj->ki", L, update.law.signal(e))


def constrained(update: Update) -> bool:
    """Whether `update` is constrained norm-optimal ILC (a QP within bounds, not linear)."""
    return isinstance(update, NormOptimal) and hasattr(update, "bounds")


def constrained_delta(update: Update, trial: Trial, lin: Linearization, du: np.ndarray,
                      e: np.ndarray) -> np.ndarray:
    """A constrained update's change of u_ff on the linear model's trial with input error
    du, (N, nv): the reference trial moved by the linearization's states, its feedback's
    reaction and error e (N+1, 2m); the bounds hold for the absolute input u* + du. The
    step is not checked on the nonlinear model here (the prediction is the linear one)."""
    N, nx, nv = lin.B.shape
    dx = np.zeros((N + 1, nx))
    for k in range(N):
        dx[k + 1] = lin.A[k] @ dx[k] + lin.B[k] @ du[k]
    u_fb = np.einsum("kij,kj->ki", update.feedback_jacobian(lin, trial), dx[:-1])  # type: ignore[attr-defined]
    u_ff = trial.u_ff + du
    q = trial.q + dx[:, :nv] if trial.q.shape[1] == nv else trial.q  # (position bounds
    moved = Trial(trial.index, trial.t, q, trial.v + dx[:, nv:], u_ff,  # need nq == nv)
                  u_fb, u_ff + u_fb, trial.y, trial.r, e, trial.J)
    model = update.model  # type: ignore[attr-defined]
    update.model = None  # type: ignore[attr-defined]
    try:
        return update.delta(moved)
    finally:
        update.model = model  # type: ignore[attr-defined]


def iterate(updates: list[Update], trial: Trial, lin: Linearization, du0: np.ndarray,
            n: int, q_filter: Callable[[np.ndarray], np.ndarray] | None = None,
            tol: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The linear model's learning loop without its lifted matrix, O(N) per iteration:

        e^i = -G_bar du^i (simulated),  du^{i+1} = Q_f(du^i + sum_j delta_j(e^i))

    from the input error du0 (N nv,), for n iterations or until J < tol. Returns
    (J_0..J_i, the last du); J is inf after a non-finite du."""
    du = du0.reshape(trial.u_ff.shape)
    J: list[float] = []
    for i in range(n + 1):
        e = response(lin, du)
        J.append(tracking_cost(trial.t, e) if np.isfinite(e).all() else np.inf)
        if i == n or not np.isfinite(J[-1]) or (tol is not None and J[-1] < tol):
            break
        du = du + sum(constrained_delta(u, trial, lin, du, e) if constrained(u)
                      else linear_delta(u, trial, lin, e) for u in updates)
        if q_filter is not None:
            du = q_filter(du)
    return np.array(J), du.ravel()


def _verdict_iterated(J: np.ndarray, tol: float | None, J_max: float, size: int,
                      max_lifted: int, bounded: bool = False) -> tuple[bool, str]:
    """The verdict from an iterated prediction (no spectral radius: no lifted matrix);
    bounded: a constrained update took part (its QP each iteration)."""
    how = ("linear model iterated in O(N) with the constrained update's QP each iteration"
           if bounded else
           f"linear model iterated in O(N) (N nv = {size} > {max_lifted}: no lifted matrix)")
    blown = np.flatnonzero(~(J <= J_max))
    if blown.size:
        return False, (f"fails: the predicted J exceeds J_factor J_0 at iteration "
                       f"{blown[0]} ({how})")
    if tol is None:
        return True, (f"runs its {_count(len(J) - 1, 'iteration')}: predicted J "
                      f"{J[0]:.3g} -> {J[-1]:.3g} ({how})")
    if J[-1] < tol:
        return True, (f"converges: predicted J < {tol:g} after "
                      f"{_count(len(J) - 1, 'iteration')} ({how})")
    return False, (f"too slow: predicted J after {_count(len(J) - 1, 'iteration')} is "
                   f"{J[-1]:.3g} >= {tol:g} ({how})")


def _verdict(rho: float, sig: float, J: np.ndarray | None, tol: float | None,
             J_max: float) -> tuple[bool, str]:
    """tol: the phase's tolerance, or None for a phase with a fixed number of updates;
    J_max: the divergence rule's bound on J."""
    how = "monotonically" if sig < 1.0 else "not monotonically"
    if rho > 1.0 + 1e-9:
        return False, f"fails: spectral radius {fmt(rho)} > 1, the iteration diverges"
    if J is None:
        return rho < 1.0, f"spectral radius {fmt(rho)}, ||T|| = {fmt(sig)} ({how})"
    blown = np.flatnonzero(~(J <= J_max))
    if blown.size:
        return False, (f"fails: the predicted J exceeds J_factor J_0 at iteration "
                       f"{blown[0]} (transient growth; spectral radius {fmt(rho)})")
    if tol is None:
        return True, (f"runs its {_count(len(J) - 1, 'iteration')} ({how}): predicted J "
                      f"{J[0]:.3g} -> {J[-1]:.3g}")
    reached = np.flatnonzero(J < tol)
    if reached.size:
        return True, (f"converges ({how}): predicted J < {tol:g} after "
                      f"{_count(reached[0], 'iteration')}")
    return False, (f"too slow: predicted J after {_count(len(J) - 1, 'iteration')} is "
                   f"{J[-1]:.3g} >= {tol:g} (spectral radius {fmt(rho)})")


def fmt(x: float) -> str:
    """3 significant digits, or enough to tell a number close to 1 from 1."""
    return f"{x:.3g}" if abs(x - 1.0) > 1e-3 else f"{x:.10f}".rstrip("0").rstrip(".")


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"
