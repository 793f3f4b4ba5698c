"""Which QP solver for constrained norm-optimal ILC: the same QP at real size, each solver.

The Panda torque circle (configs/constrained/panda_torque_limited.yaml: 1 kHz, T = 2 s,
N = 2000, 7 joints: 42 000 variables, 28 000 dynamics equalities) after trial 0, with the
effort bounds of joints 2 and 4 set to 70 % of the peak the unconstrained update predicts
and the rate bound 1000 N m/s, so both are active. Each solver gets the stage-ordered
sparse QP of `ilc_pin.learning.constrained_qp` (the dynamics as equalities, never the dense
lifted matrix) at its tightest documented tolerance that it reaches; reported: the solve
time (setup included, and a second solve with new vectors where the solver can update),
its status, iterations and the largest |du - du_ref| against the tightest solution found
(PIQP at 1e-12), beside one trial's time. "next solve" re-solves the same QP through the
solver's update path (warm-started where the solver can: OSQP, proxsuite): a lower bound
on what the next update, whose vectors differ, costs.

    python benchmarks/constrained_solvers.py [--solvers piqp_multistage,piqp,clarabel,osqp,proxsuite]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from ilc_pin.config.sections import load_config
from ilc_pin.experiment import build_experiment
from ilc_pin.learning import constrained_qp as cq
from ilc_pin.learning.constrained import ConstrainedNormOptimal

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "configs" / "constrained" / "panda_torque_limited.yaml"


def problem():  # type: ignore[no-untyped-def]
    cfg = load_config(CONFIG)
    ex = build_experiment(cfg)
    update = ex.loop.phases[0].updates[0]
    N, nv = cfg.time.N, ex.robot.nv
    start = time.perf_counter()
    trial = ex.runner.run(0, np.zeros((N, nv)))
    t_trial = time.perf_counter() - start
    lin = update.frozen
    du0 = update.unconstrained(trial)
    free = ConstrainedNormOptimal(update.learner, update.Q, update.R, update.S,
                                  cq.Bounds(effort=np.full(nv, 1e9)))
    st0 = cq.structure(lin, update.Q, update.R, update.S, free.bounds,
                       free.feedback_jacobian(lin, trial), free.P_in)
    peak = np.abs(free.command(trial) + st0.rows(cq.stack(du0, cq.rollout(lin, du0)))
                  .reshape(N, nv)).max(0)
    effort = np.array(update.bounds.effort, float)
    effort[[1, 3]] = 0.7 * peak[[1, 3]]
    bounds = cq.Bounds(effort=effort, rate=np.full(nv, 1000.0))
    c = ConstrainedNormOptimal(update.learner, update.Q, update.R, update.S, bounds)
    c.freeze(lin, update.gains)
    st = c._structure(lin, trial)
    return st, c._vectors(st, lin, trial), t_trial


def run_piqp(st, vec, multistage: bool):  # type: ignore[no-untyped-def]
    import piqp

    s = piqp.SparseSolver()
    s.settings.verbose = False
    s.settings.eps_abs = s.settings.eps_rel = 1e-12
    s.settings.kkt_solver = (piqp.KKTSolver.sparse_multistage if multistage
                             else piqp.KKTSolver.sparse_ldlt)
    t0 = time.perf_counter()
    s.setup(st.P, vec.c, st.Aeq, np.zeros(st.Aeq.shape[0]), st.G, vec.l, vec.h, vec.x_lb,
            vec.x_ub)
    status = s.solve()
    x, it = np.array(s.result.x), s.result.info.iter
    t1 = time.perf_counter()
    s.update(c=vec.c, h_l=vec.l, h_u=vec.h)  # the next update: same structure, new vectors
    s.solve()
    return x, t1 - t0, time.perf_counter() - t1, status.name, it


def run_clarabel(st, vec):  # type: ignore[no-untyped-def]
    import clarabel

    n = st.P.shape[0]
    box = np.isfinite(vec.x_lb) | np.isfinite(vec.x_ub)
    I = sp.eye(n, format="csc")[box]
    A = sp.vstack([st.Aeq, st.G, -st.G, I, -I], format="csc")
    b = np.concatenate([np.zeros(st.Aeq.shape[0]), vec.h, -vec.l, vec.x_ub[box],
                        -vec.x_lb[box]])
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = 1e-10
    t0 = time.perf_counter()
    sol = clarabel.DefaultSolver(sp.triu(st.P, format="csc"), vec.c, A, b,
                                 [clarabel.ZeroConeT(st.Aeq.shape[0]),
                                  clarabel.NonnegativeConeT(A.shape[0] - st.Aeq.shape[0])],
                                 s).solve()
    return np.array(sol.x), time.perf_counter() - t0, None, str(sol.status), sol.iterations


def run_osqp(st, vec):  # type: ignore[no-untyped-def]
    import osqp

    n = st.P.shape[0]
    A = sp.vstack([st.Aeq, st.G, sp.eye(n, format="csc")], format="csc")
    lo = np.concatenate([np.zeros(st.Aeq.shape[0]), vec.l, vec.x_lb])
    hi = np.concatenate([np.zeros(st.Aeq.shape[0]), vec.h, vec.x_ub])
    m = osqp.OSQP()
    t0 = time.perf_counter()
    m.setup(sp.triu(st.P, format="csc"), vec.c, A, lo, hi, verbose=False, eps_abs=1e-8,
            eps_rel=1e-8, max_iter=50000, polishing=True)
    r = m.solve()
    x, it, status = np.array(r.x), r.info.iter, r.info.status
    t1 = time.perf_counter()
    m.update(q=vec.c)  # warm-started from the last solution
    m.solve()
    return x, t1 - t0, time.perf_counter() - t1, status, it


def run_proxsuite(st, vec):  # type: ignore[no-untyped-def]
    import proxsuite

    n = st.P.shape[0]
    box = np.isfinite(vec.x_lb) | np.isfinite(vec.x_ub)
    C = sp.vstack([st.G, sp.eye(n, format="csc")[box]], format="csc")
    lo, hi = np.concatenate([vec.l, vec.x_lb[box]]), np.concatenate([vec.h, vec.x_ub[box]])
    qp = proxsuite.proxqp.sparse.QP(n, st.Aeq.shape[0], C.shape[0])
    qp.settings.eps_abs = 1e-9
    qp.settings.verbose = False
    qp.settings.max_iter = 20000
    t0 = time.perf_counter()
    qp.init(st.P, vec.c, st.Aeq, np.zeros(st.Aeq.shape[0]), C, lo, hi)
    qp.solve()
    x, it = np.array(qp.results.x), qp.results.info.iter
    status = str(qp.results.info.status)
    t1 = time.perf_counter()
    qp.settings.initial_guess = proxsuite.proxqp.WARM_START_WITH_PREVIOUS_RESULT
    qp.update(g=vec.c)
    qp.solve()
    return x, t1 - t0, time.perf_counter() - t1, status, it


RUN = {"piqp_multistage": lambda st, v: run_piqp(st, v, True),
       "piqp": lambda st, v: run_piqp(st, v, False), "clarabel": run_clarabel,
       "osqp": run_osqp, "proxsuite": run_proxsuite}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--solvers", default="piqp_multistage,piqp,clarabel,osqp,proxsuite")
    args = p.parse_args()
    st, vec, t_trial = problem()
    print(f"N = {st.N}, {st.P.shape[0]} variables, {st.Aeq.shape[0]} equalities, "
          f"{st.G.shape[0]} inequality rows; one trial {t_trial:.3f} s")
    ref = None
    print("| solver | first solve [s] | next solve [s] | status | iterations | max abs(du - du_ref) [N m] |")
    print("|---|---|---|---|---|---|")
    for name in args.solvers.split(","):
        x, t_first, t_next, status, it = RUN[name](st, vec)
        du = cq.split(st, x)[0]
        ref = du if ref is None else ref
        nxt = "-" if t_next is None else f"{t_next:.2f}"
        print(f"| {name} | {t_first:.2f} | {nxt} | {status} | {it} | "
              f"{np.abs(du - ref).max():.2e} |", flush=True)


if __name__ == "__main__":
    main()
