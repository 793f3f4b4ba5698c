"""Constrained norm-optimal ILC: the norm-optimal update within bounds on the next trial.

The same cost and the same linearization as `NormOptimal` (the prediction or the last
trial), plus bounds on the applied input, its rate and the predicted joint positions and
velocities (`constrained_qp.py`). Each update first takes the unconstrained minimiser (the
Riccati sweep): if the linear model predicts it within every bound it is also the
constrained minimiser (the QP is convex) and is returned as it is. Otherwise the sparse
QP is solved by the first of three methods that converges, the later ones taking over
for this and every later update where one does not:

- the primal-dual active-set method of `active_set.py` (one Riccati recursion per step,
  warm-started from the last update's active set: exact, and the fastest where it
  converges, as it does with effort bounds);
- the interior-point method of `interior_point.py` (one Riccati factorization per Newton
  iteration, started from the last update's multipliers), for rate bounds, on which the
  active-set method wanders; it bounds the applied input and its rate only;
- PIQP (a proximal interior-point method) with its multistage KKT solver, which
  factorises the stage-ordered problem block by block, for the rest: bounds on the
  commanded feedforward's rate, and position or velocity bounds the other two leave
  violated. With a frozen linearization PIQP is set up once and each update only changes
  the vectors (it starts each solve from its own centred point).

With `model_passes` > 0 and the learner's model (`use_model`), the new input is then run
on that (nonlinear) model, whose trial is what the safety gate checks; where its applied
input leaves an effort or rate bound, the bounds of the rows are moved by the model's
error (its rows less the linear prediction's) and the QP solved again.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np

from ilc_pin.errors import LinearizationError, SolverError
from ilc_pin.learning import constrained_qp as cq
from ilc_pin.learning.active_set import ActiveSet
from ilc_pin.learning.base import LearnerModel
from ilc_pin.learning.interior_point import InteriorPoint
from ilc_pin.learning.linearization import Linearization
from ilc_pin.learning.norm_optimal import NormOptimal, riccati_apply
from ilc_pin.sim.rollout import TrialRunner
from ilc_pin.trial import Trial

log = logging.getLogger(__name__)

#: slack [in the bound's unit] below which a predicted value counts as within its bound
FEASIBILITY_TOL = 1e-9

#: relative back-off of every bound in the QP, so that its solution (met to the solver's
#: tolerance) is within the bound itself, not 1e-14 beyond it
BACKOFF = 1e-8


def backed_off(b: cq.Bounds) -> cq.Bounds:
    """The bounds moved inwards by BACKOFF (relative to their size)."""
    def shrink(x: np.ndarray | None) -> np.ndarray | None:
        return None if x is None else x * (1.0 - BACKOFF)

    q_min, q_max = b.q_min, b.q_max
    if q_min is not None and q_max is not None:
        pad = BACKOFF * np.maximum(np.abs(q_min), np.abs(q_max))
        q_min, q_max = q_min + pad, q_max - pad
    return cq.Bounds(shrink(b.effort), shrink(b.rate), q_min, q_max, shrink(b.v_max),
                     b.feedforward_rate)


class PiqpSolver:
    """One QP structure set up in PIQP; `solve` takes the trial's vectors."""

    def __init__(self, st: cq.Structure, vec: cq.Vectors, eps: float,
                 max_iter: int = 250) -> None:
        import piqp  # a dependency of the constrained law only

        self.st = st
        self.solver = piqp.SparseSolver()
        s = self.solver.settings
        s.verbose = False
        s.kkt_solver = piqp.KKTSolver.sparse_multistage
        s.eps_abs = s.eps_rel = eps
        s.max_iter = max_iter
        self._ok = piqp.Status.PIQP_SOLVED
        self.solver.setup(st.P, vec.c, st.Aeq, np.zeros(st.Aeq.shape[0]), st.G, vec.l,
                          vec.h, vec.x_lb, vec.x_ub)
        self._setup_with: cq.Vectors | None = vec  # until the first solve

    def solve(self, vec: cq.Vectors, max_iter: int | None = None) -> np.ndarray:
        """The QP's minimiser z for the trial's vectors; max_iter: the iterations allowed
        from now on (None: as set up)."""
        if max_iter is not None:
            self.solver.settings.max_iter = max_iter
        if vec is not self._setup_with:  # (a rehearsal sets up with another trial's)
            self.solver.update(c=vec.c, h_l=vec.l, h_u=vec.h, x_l=vec.x_lb, x_u=vec.x_ub)
        self._setup_with = None
        status = self.solver.solve()
        if status != self._ok:
            raise SolverError(
                f"the constrained update's QP was not solved: PIQP status {status.name} "
                f"after {self.solver.result.info.iter} iterations; the bounds may leave no "
                "feasible update on the linear model (loosen `constraints`), or the "
                "weights are badly scaled")
        return np.asarray(self.solver.result.x, float)


class ConstrainedNormOptimal(NormOptimal):
    """`NormOptimal` within `bounds` (constrained_qp.Bounds). eps: the QP's absolute and
    relative tolerance on residuals and the duality gap; max_iter: the solver's iterations
    at most (a QP not solved within them raises SolverError)."""

    def __init__(self, learner: LearnerModel, Q: np.ndarray, R: np.ndarray,
                 S: np.ndarray | None, bounds: cq.Bounds, along: Trial | None = None,
                 eps: float = 1e-10) -> None:
        self.bounds = bounds
        self.qp_bounds = backed_off(bounds)
        self.eps = eps
        self.max_iter = 250
        self._qp: tuple[Linearization, np.ndarray, cq.Structure, PiqpSolver | None] | None = None
        self.qp_solves = 0
        #: solve by the active-set method first (active_set.py), PIQP where it does not apply
        self.active_set = True
        #: start the active-set method from the last update's active set
        self.warm_start = True
        #: per QP solved: the active-set method's Riccati steps (0: solved by PIQP)
        self.steps: list[int] = []
        #: the steps of the rehearsal on the learner's prediction (`rehearse`), or None;
        #: the method that solved its QP (as in `solved_by`), or None
        self.rehearsal: int | None = None
        self.rehearsed_by: str | None = None
        self._rehearsing = False
        self._as: tuple[cq.Structure, ActiveSet] | None = None
        #: then by the interior-point method on the Riccati structure (interior_point.py)
        #: where the active-set method does not converge or apply, PIQP where neither does
        self.interior_point = True
        self._ip: tuple[cq.Structure, InteriorPoint] | None = None
        #: per QP solved: which method solved it ("active set", "interior point", "PIQP")
        self.solved_by: list[str] = []
        #: per QP the interior-point method solved: its Newton iterations
        self.iterations: list[int] = []
        #: the learner's model's trial runner (`use_model`), None: no model check
        self.model: TrialRunner | None = None
        #: model checks after the QP (`ConstraintsCfg.model_passes`)
        self.model_passes = 0
        #: q (K, nv) -> the torque the robot adds to the input (its gravity), (K, nv): the
        #: effort bound is then on input plus it (`constraints.added_torque`); None: input
        self.added: Callable[[np.ndarray], np.ndarray] | None = None
        super().__init__(learner, Q, R, S, "riccati", along)
        self.P_in = np.eye(learner.nv) if learner.input_gain is None else learner.input_gain

    def rehearse(self, trial: Trial) -> None:
        """One update along `trial`, the learner's own prediction of the first trial, taken
        when the linearization is frozen (before trial 0); its step is dropped, what it
        leaves is kept: the QP's structure, the active set (the first real update's warm
        start) or PIQP's setup, and which methods did not converge (the interior-point
        method's multipliers are dropped: on the MuJoCo rate case of
        benchmarks/constrained_update.py the first update took 15 iterations from them
        and 13 from its cold start). A QP that cannot be solved here is left for the
        first real update to report. `rehearsal`: the active-set steps it took (0: another
        method, `rehearsed_by`), or None."""
        if self.frozen is None or self.unusable is not None:
            return
        self._rehearsing = True
        try:
            self.delta(trial)
        except (SolverError, LinearizationError, np.linalg.LinAlgError) as exc:
            log.info("constrained update: no rehearsal on the learner's prediction (%s); "
                     "the first update starts cold", exc)
            return
        finally:
            self._rehearsing = False
        self.rehearsal = self.steps[-1] if self.steps else None
        self.rehearsed_by = self.solved_by[-1] if self.solved_by else None
        if self._ip is not None:  # its multipliers are a worse start than unit ones: the
            self._ip[1].last = None  # first update took 15 iterations from them, 13 cold
        self.steps.clear()
        self.solved_by.clear()
        self.iterations.clear()
        self.qp_solves = 0

    def use_model(self, model: TrialRunner) -> None:
        """Check each step on `model`, the learner's model's trial runner
        (prediction.model_runner): see `model_passes`."""
        self.model = model

    def delta(self, trial: Trial) -> np.ndarray:
        if self.unusable is not None:
            raise LinearizationError(self.unusable)
        lin = self.frozen if self.frozen is not None else self.linearize(trial)
        du = self.unconstrained(trial, lin)
        st = self._structure(lin, trial)
        vec = self._vectors(st, lin, trial)
        z0 = cq.stack(du, cq.rollout(lin, du))
        if not self.within(st, vec, z0):
            du = self.solve_qp(lin, trial, st, vec, z0)
        vec0 = vec
        if self._rehearsing:  # what the rehearsal leaves is the first QP's; no passes
            return du
        for _ in range(self.model_passes if self.model is not None else 0):
            d = self.model_error(st, lin, trial, du)
            if d is None:
                break
            vec = cq.Vectors(vec0.c, vec0.l - d, vec0.h - d, vec0.x_lb, vec0.x_ub)
            du = self.solve_qp(lin, trial, st, vec, z0)
        else:
            if self.model_passes and self.model_error(st, lin, trial, du) is not None:
                log.warning("constrained update: after %d passes the learner's model still "
                            "predicts the next trial's input beyond its bounds",
                            self.model_passes)
        return du

    def model_error(self, st: cq.Structure, lin: Linearization, trial: Trial,
                    du: np.ndarray) -> np.ndarray | None:
        """Where the learner's model's trial with u_ff + du leaves an effort or rate bound:
        its rows (G z's) less the linear model's, shape (rows,), by which the rows' bounds
        are moved for the next pass (so that the linear prediction plus this error is
        within them); None if the model's trial is within every such bound (or diverges:
        nothing to compare), or there is no model (`use_model`)."""
        if self.model is None or not st.n_rows:
            return None
        pred = self.model.run(0, trial.u_ff + du)
        if pred.diverged:
            return None
        b, c = self.qp_bounds, self.command(trial)
        out, over = [], False
        if b.effort is not None:
            joint, change = pred.u, pred.u - c
            if self.added is not None:  # the rows' frame holds the trial's added torque
                g_pred, g_trial = self.added(pred.q[:-1]), self.added(trial.q[:-1])
                joint, change = pred.u + g_pred, change + (g_pred - g_trial)
            out.append(change)
            over |= bool(np.any(np.abs(joint) > self.bounds.effort))
        if b.rate is not None:
            out.append(np.diff(pred.u - c, axis=0))
            over |= bool(np.any(np.abs(np.diff(pred.u, axis=0)) / self.learner.dt
                                > self.bounds.rate))
        if not over:
            return None
        if st.ff_rate_rows:  # the feedforward is what is commanded: no model error
            out.append(np.zeros((st.N - 1, st.nv)))
        g_model = np.concatenate([x.ravel() for x in out])
        return g_model - st.rows(cq.stack(du, cq.rollout(lin, du)))

    def unconstrained(self, trial: Trial, lin: Linearization | None = None) -> np.ndarray:
        """The unconstrained norm-optimal du (`NormOptimal` without its projection onto
        the saturation limit: the bounds take its place), shape (N, nv); lin: the
        linearization along `trial` if already computed (`last_trial`)."""
        e, u = trial.e[1:], trial.u_ff
        if self.gains is not None:
            return riccati_apply(self.frozen, self.gains, e, u, self.Q, self.S)  # type: ignore[arg-type]
        lin = self.linearize(trial) if lin is None else lin
        return self.solve(lin, e, u, self.Q, self.R, self.S)

    def solve_qp(self, lin: Linearization, trial: Trial, st: cq.Structure | None = None,
                 vec: cq.Vectors | None = None, z0: np.ndarray | None = None) -> np.ndarray:
        """du from the QP (also where the unconstrained du is within the bounds); z0: the
        unconstrained solution if already computed."""
        st = self._structure(lin, trial) if st is None else st
        vec = self._vectors(st, lin, trial) if vec is None else vec
        assert self._qp is not None
        self.qp_solves += 1
        reduced = not st.ff_rate_rows and np.linalg.cond(self.P_in) < 1e12
        if self.active_set and reduced:
            z0 = self._z0(lin, trial) if z0 is None else z0
            found = self._active_set(lin, trial).solve(vec, z0)
            if found is not None:
                self.steps.append(found.steps)
                self.solved_by.append("active set")
                return cq.split(st, found.z)[0]
            self.active_set = False  # it did not converge: not tried again
            log.info("constrained update: the active-set method did not converge; the "
                     "interior-point method solves this and the later updates")
        if self.interior_point and reduced:
            z0 = self._z0(lin, trial) if z0 is None else z0
            done = self._interior_point(lin, trial).solve(vec, z0)
            if done is not None:
                self.steps.append(0)
                self.solved_by.append("interior point")
                self.iterations.append(done.iterations)
                return cq.split(st, done.z)[0]
            self.interior_point = False
            log.info("constrained update: the interior-point method did not converge; "
                     "PIQP solves this and the later updates")
        self.steps.append(0)
        self.solved_by.append("PIQP")
        solver = self._qp[3]
        if solver is None:
            solver = PiqpSolver(st, vec, self.eps, self.max_iter)
            self._qp = self._qp[:3] + (solver,)
        if self._rehearsing:  # the setup is what a rehearsal leaves PIQP (no warm start)
            return np.zeros((st.N, st.nv))
        return cq.split(st, solver.solve(vec, self.max_iter))[0]

    def _z0(self, lin: Linearization, trial: Trial) -> np.ndarray:
        du = self.unconstrained(trial, lin)
        return cq.stack(du, cq.rollout(lin, du))

    def _active_set(self, lin: Linearization, trial: Trial) -> ActiveSet:
        """The active-set solver of the current structure (kept with it: its last active
        set is the next update's warm start)."""
        assert self._qp is not None
        if self._as is None or self._as[0] is not self._qp[2]:
            solver = ActiveSet(self._qp[2], lin, self._qp[1], self.P_in, self.Q, self.R,
                               self.S)
            if self._as is not None:  # a new linearization: the same rows, the last set
                solver.W = self._as[1].W
            self._as = (self._qp[2], solver)
        self._as[1].warm = self.warm_start
        return self._as[1]

    def _interior_point(self, lin: Linearization, trial: Trial) -> InteriorPoint:
        """The interior-point solver of the current structure (its last multipliers are
        the next update's start)."""
        assert self._qp is not None
        if self._ip is None or self._ip[0] is not self._qp[2]:
            solver = InteriorPoint(self._active_set(lin, trial))
            if self._ip is not None:  # a new linearization: the same rows, the last duals
                solver.last = self._ip[1].last
            self._ip = (self._qp[2], solver)
        self._ip[1].warm = self.warm_start
        return self._ip[1]

    def within(self, st: cq.Structure, vec: cq.Vectors, z: np.ndarray) -> bool:
        """Whether z meets every bound of the QP (to FEASIBILITY_TOL)."""
        g = st.rows(z)
        return bool(np.all(g <= vec.h + FEASIBILITY_TOL) and np.all(g >= vec.l - FEASIBILITY_TOL)
                    and np.all(z <= vec.x_ub + FEASIBILITY_TOL)
                    and np.all(z >= vec.x_lb - FEASIBILITY_TOL))

    # ---- the QP's parts --------------------------------------------------------------
    def feedback_jacobian(self, lin: Linearization, trial: Trial) -> np.ndarray:
        return self.linearize.feedback_jacobian(trial.q[:-1], lin.C[:-1], trial.e[:-1])

    def _structure(self, lin: Linearization, trial: Trial) -> cq.Structure:
        if self._qp is not None and self._qp[0] is lin:
            return self._qp[2]
        K_x = self.feedback_jacobian(lin, trial)
        st = cq.structure(lin, self.Q, self.R, self.S, self.qp_bounds, K_x, self.P_in)
        self._qp = (lin, K_x, st, None)
        return st

    def _vectors(self, st: cq.Structure, lin: Linearization, trial: Trial) -> cq.Vectors:
        added = None if self.added is None or self.bounds.effort is None else self.added(
            trial.q[:-1])
        return cq.vectors(st, self.Q, self.S, lin.C, trial.e[1:], trial.u_ff,
                          self.command(trial), trial.q, trial.v, self.qp_bounds,
                          self.learner.dt, trial.u_ff @ self.P_in.T, added)

    def command(self, trial: Trial) -> np.ndarray:
        """c_k = P u_ff_k + u_fb_k, the trial's input before saturation, shape (N, nv)."""
        return trial.u_ff @ self.P_in.T + trial.u_fb
