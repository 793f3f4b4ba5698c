"""Constrained norm-optimal ILC: with no bound active it is the unconstrained update; with
bounds it is the QP's minimiser (checked against cvxpy), the bounds hold on the linear
model, the config's bounds are checked before trial 0, and a QP the solver cannot solve
ends the run as an outcome."""

from __future__ import annotations

import itertools
import logging

import numpy as np
import pytest
from noilc_helpers import NOILC, closed_loop, config, config_data, planar

from ilc_pin.errors import ConfigError, SolverError
from ilc_pin.experiment import build_experiment
from ilc_pin.learning import constrained_qp as cq
from ilc_pin.learning.constrained import ConstrainedNormOptimal
from ilc_pin.learning.linearization import Linearizer
from ilc_pin.learning.norm_optimal import solve_riccati
from ilc_pin.model.outputs import JointOutput
from ilc_pin.store.results import load_run

DT = 0.005
Q = np.diag([1.0, 1.0, 0.01, 0.01])
R = 1e-6 * np.eye(2)


def case(N: int = 40):
    learner, _, trial = closed_loop(planar(), JointOutput(2),
                                         np.hstack([10 * np.eye(2), 5 * np.eye(2)]), DT, N,
                                         None, u_scale=3.0)
    return learner, trial


def predicted(update: ConstrainedNormOptimal, trial, du: np.ndarray) -> dict[str, np.ndarray]:
    """The linear model's next trial: applied input, its rate, q and v, after du."""
    lin = Linearizer(update.learner)(trial)
    dx = cq.rollout(lin, du)
    K = update.feedback_jacobian(lin, trial)
    nv = du.shape[1]
    dx0 = np.vstack([np.zeros(2 * nv), dx[:-1]])
    u = update.command(trial) + du + np.einsum("kij,kj->ki", K, dx0)
    return {"u": u, "rate": np.diff(u, axis=0) / DT, "q": trial.q[1:] + dx[:, :nv],
            "v": trial.v[1:] + dx[:, nv:]}


def unconstrained(learner, trial) -> np.ndarray:
    return solve_riccati(Linearizer(learner)(trial), trial.e[1:], trial.u_ff, Q, R,
                         np.zeros((2, 2)))


def test_with_no_bound_active_the_update_is_the_unconstrained_one() -> None:
    learner, trial = case()
    du0 = unconstrained(learner, trial)
    p = predicted(ConstrainedNormOptimal(learner, Q, R, None, cq.Bounds()), trial, du0)
    loose = cq.Bounds(effort=1.01 * np.abs(p["u"]).max(0), rate=1.01 * np.abs(p["rate"]).max(0),
                      q_min=p["q"].min(0) - 0.01, q_max=p["q"].max(0) + 0.01,
                      v_max=1.01 * np.abs(p["v"]).max(0))
    update = ConstrainedNormOptimal(learner, Q, R, None, loose)
    np.testing.assert_allclose(update.delta(trial), du0, rtol=0, atol=1e-8)
    assert update.qp_solves == 0
    # and the QP itself, solved where no bound is active, finds the same minimiser
    du = update.solve_qp(Linearizer(learner)(trial), trial)
    assert np.abs(du - du0).max() <= 1e-6 * np.abs(du0).max()


def tight_bounds(learner, trial) -> cq.Bounds:
    p = predicted(ConstrainedNormOptimal(learner, Q, R, None, cq.Bounds()), trial,
                  unconstrained(learner, trial))
    return cq.Bounds(effort=0.6 * np.abs(p["u"]).max(0), rate=0.7 * np.abs(p["rate"]).max(0),
                     q_min=p["q"].min(0) - 0.5, q_max=p["q"].max(0) + 0.5,
                     v_max=1.5 * np.abs(p["v"]).max(0))


def test_an_active_bound_is_met_with_equality_and_every_bound_holds() -> None:
    learner, trial = case()
    bounds = tight_bounds(learner, trial)
    update = ConstrainedNormOptimal(learner, Q, R, None, bounds)
    du = update.delta(trial)
    assert update.qp_solves == 1
    p = predicted(update, trial, du)
    tol = 1e-6
    assert np.all(np.abs(p["u"]) <= bounds.effort + tol)
    assert np.all(np.abs(p["rate"]) <= bounds.rate + tol)
    assert np.all(p["q"] >= bounds.q_min - tol) and np.all(p["q"] <= bounds.q_max + tol)
    assert np.all(np.abs(p["v"]) <= bounds.v_max + tol)
    # the effort bound is active: some joint reaches it
    assert np.isclose(np.abs(p["u"]).max(), bounds.effort[np.argmax(np.abs(p["u"]).max(0))],
                      rtol=0, atol=1e-6)
    assert np.abs(du - unconstrained(learner, trial)).max() > 0.1


def test_the_update_is_the_minimiser_cvxpy_finds_for_the_same_qp() -> None:
    cp = pytest.importorskip("cvxpy")
    learner, trial = case(25)
    bounds = tight_bounds(learner, trial)
    update = ConstrainedNormOptimal(learner, Q, R, None, bounds)
    du = update.delta(trial)
    # the same QP written out in cvxpy from the lifted model dy = G_bar du
    lin = Linearizer(learner)(trial)
    N, nx, nv = lin.B.shape
    K = update.feedback_jacobian(lin, trial)
    d = cp.Variable((N, nv))
    x = [np.zeros(nx)]
    for k in range(N):
        x.append(lin.A[k] @ x[-1] + lin.B[k] @ d[k])
    e = trial.e[1:]
    cost = sum(cp.quad_form(e[k] - lin.C[k + 1] @ x[k + 1], Q) for k in range(N))
    cost += sum(cp.quad_form(d[k], R) for k in range(N))
    c = update.command(trial)
    u = [c[k] + d[k] + K[k] @ x[k] for k in range(N)]
    cons = [cp.abs(u[k]) <= bounds.effort for k in range(N)]
    cons += [cp.abs(u[k + 1] - u[k]) <= bounds.rate * DT for k in range(N - 1)]
    cons += [trial.q[k + 1] + x[k + 1][:nv] >= bounds.q_min for k in range(N)]
    cons += [trial.q[k + 1] + x[k + 1][:nv] <= bounds.q_max for k in range(N)]
    cons += [cp.abs(trial.v[k + 1] + x[k + 1][nv:]) <= bounds.v_max for k in range(N)]
    problem = cp.Problem(cp.Minimize(cost), cons)
    problem.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    assert problem.status == "optimal"
    np.testing.assert_allclose(du, d.value, rtol=0, atol=1e-5 * np.abs(d.value).max())


def test_the_active_set_method_finds_the_interior_point_solvers_minimiser() -> None:
    learner, trial = case()
    b = tight_bounds(learner, trial)
    for bounds in (cq.Bounds(effort=b.effort), cq.Bounds(rate=b.rate)):
        fast = ConstrainedNormOptimal(learner, Q, R, None, bounds)
        du = fast.delta(trial)
        piqp = ConstrainedNormOptimal(learner, Q, R, None, bounds, eps=1e-12)  # a tight reference
        piqp.active_set = piqp.interior_point = False
        ref = piqp.delta(trial)
        assert fast.steps[0] > 0 and piqp.steps == [0]  # each by its own method
        assert fast.solved_by == ["active set"] and piqp.solved_by == ["PIQP"]
        np.testing.assert_allclose(du, ref, rtol=0, atol=1e-7 * np.abs(ref).max())
        # warm-started from its own active set, the same QP takes one step
        assert np.array_equal(fast.delta(trial), du) or np.abs(fast.delta(trial) - du).max() < 1e-12
        assert fast.steps[-1] == 1


def active_set_solver(bounds_of=tight_bounds, N: int = 40):
    from ilc_pin.learning.active_set import ActiveSet

    learner, trial = case(N)
    update = ConstrainedNormOptimal(learner, Q, R, None, bounds_of(learner, trial))
    lin = Linearizer(learner)(trial)
    st = update._structure(lin, trial)
    vec = update._vectors(st, lin, trial)
    solver = ActiveSet(st, lin, update.feedback_jacobian(lin, trial), update.P_in, Q, R,
                       np.zeros((2, 2)))
    return learner, trial, st, vec, solver


@pytest.mark.parametrize("compiled", [True, False])
def test_with_no_row_active_the_active_set_step_is_the_unconstrained_update(
        compiled: bool) -> None:
    learner, trial, st, vec, solver = active_set_solver()
    solver.use_fast = compiled
    z, _, _ = solver.equality_qp(np.zeros(len(vec.l), np.int8), vec)
    np.testing.assert_allclose(cq.split(st, z)[0], unconstrained(learner, trial), rtol=0,
                               atol=1e-8)


def some_rows(st: cq.Structure, rng: np.random.Generator) -> np.ndarray:
    """An active set: effort rows of both joints in runs, rate rows in runs beside them
    (some linking a run of effort rows, some alone), each at a random side."""
    W = np.zeros(st.effort_rows + st.rate_rows, np.int8)
    eff = W[:st.effort_rows].reshape(st.N, st.nv)
    rate = W[st.effort_rows:].reshape(st.N - 1, st.nv)
    eff[5:9, 0], eff[20:23, 1] = 1, -1
    rate[9:13, 0], rate[14:18, 1], rate[30:33, 0] = -1, 1, 1
    eff[35, 1] = 1
    flip = rng.random(W.shape) < 0.2
    return np.where(flip, -W, W).astype(np.int8)


def test_the_compiled_active_set_step_is_the_python_reference() -> None:
    """x, a and the gradient in a of `fast.linearize.box_lq` against equality_qp_python
    and the adjoint sweep `gradient`, with effort and rate rows (the rate state carried),
    and with effort rows alone; then a step that recomputes only the stages up to the
    last changed one gives what a full recomputation gives."""
    from ilc_pin.sim.fast import linearize as fast_linearize

    assert fast_linearize.available()
    rng = np.random.default_rng(3)
    for bounds_of in (tight_bounds, lambda lr, tr: cq.Bounds(effort=tight_bounds(lr, tr).effort)):
        _, _, st, vec, solver = active_set_solver(bounds_of)
        W = some_rows(st, rng) if st.rate_rows else np.where(
            rng.random(st.effort_rows) < 0.2, 1, 0).astype(np.int8)
        W = solver.repaired(W)
        fixed = solver.fixed_inputs(W, vec)
        assert fixed is not None
        z_ref, a_ref = solver.equality_qp_python(fixed, vec)
        g_ref = solver.gradient(z_ref, vec)
        solver.use_fast = True
        z, a, g = solver.equality_qp(W, vec)
        scale = np.abs(z_ref).max()
        np.testing.assert_allclose(z, z_ref, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(a, a_ref, rtol=0, atol=1e-9 * np.abs(a_ref).max())
        np.testing.assert_allclose(g, g_ref, rtol=0, atol=1e-9 * np.abs(g_ref).max())
        assert np.abs(g_ref).max() > 0 and np.count_nonzero(W) > 3
        # the next step changes rows up to stage 25 only: stages after it are reused
        W2 = W.copy()
        W2[:st.effort_rows].reshape(st.N, st.nv)[24:26, 0] = 1
        W2 = solver.repaired(W2)
        z2, _, g2 = solver.equality_qp(W2, vec)
        assert solver._last is not None
        fresh = active_set_solver(bounds_of)[4]  # the same QP, its store empty
        z3, _, g3 = fresh.equality_qp(W2, vec)
        np.testing.assert_allclose(z2, z3, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(g2, g3, rtol=0, atol=1e-12 * np.abs(g3).max())


def test_the_compiled_rollout_of_the_linearization_is_the_python_one() -> None:
    learner, trial = case()
    lin = Linearizer(learner)(trial)
    du = np.random.default_rng(0).normal(size=(lin.N, 2))
    np.testing.assert_allclose(cq.rollout(lin, du), cq.rollout_python(lin, du), rtol=0,
                               atol=1e-12)


def ex1b(constraints: dict, **learning) -> dict:
    data = config_data(NOILC / "ex1b_noilc.yaml")
    data["learning"]["updates"][0] |= {"constraints": constraints} | learning
    return data


def test_a_rate_bound_of_zero_is_an_error_naming_the_field() -> None:
    with pytest.raises(ConfigError, match=r"updates\[0\]\.constraints\.rate'.*joint1.*0 N m/s"):
        build_experiment(config(ex1b({"rate": [0.0, 100.0]}), NOILC))


def test_a_reference_outside_the_position_bound_is_an_error_naming_the_sample() -> None:
    # the circle reaches q1 = 1.5 rad; a margin that puts the upper limit at 1.4 rad
    data = ex1b({"position_margin": 2 * np.pi - 1.4})
    with pytest.raises(ConfigError, match=r"constraints\.position_margin'.*joint1 at sample "
                                          r"\d+ .*bound 1\.4 rad"):
        build_experiment(config(data, NOILC))


def test_a_reference_outside_the_velocity_bound_is_an_error_naming_the_sample() -> None:
    data = ex1b({"velocity_factor": 0.01})  # 1 rad/s; the circle moves at pi rad/s
    with pytest.raises(ConfigError, match=r"constraints\.velocity_factor'.*at sample 0 "):
        build_experiment(config(data, NOILC))


def test_an_effort_bound_below_the_references_need_is_a_warning(caplog) -> None:
    with caplog.at_level(logging.WARNING):
        build_experiment(config(ex1b({"effort": 0.5}), NOILC))
    assert "the reference needs more than this bound allows" in caplog.text


def test_an_infeasible_qp_is_reported_with_the_solvers_status() -> None:
    # no input at all (1e-9 N m) and positions pinned near the trial's own: the arm
    # coasts, and the reference's motion leaves no feasible update
    learner, trial = case()
    bounds = cq.Bounds(effort=np.full(2, 1e-9), q_min=trial.q[1:].min(0) - 1e-4,
                       q_max=trial.q[1:].max(0) + 1e-4)
    with pytest.raises(SolverError, match="PIQP status PIQP_PRIMAL_INFEASIBLE"):
        ConstrainedNormOptimal(learner, Q, R, None, bounds).delta(trial)


def test_a_qp_the_solver_cannot_solve_ends_the_run_as_solver_failed(tmp_path) -> None:
    cfg = config(ex1b({"effort": [6.0, 6.0]}), NOILC)
    experiment = build_experiment(cfg)
    update = experiment.loop.phases[0].updates[0]
    update.active_set = update.interior_point = False  # PIQP's failure path
    update.max_iter = 2  # too few for this QP
    summary = experiment.loop.run(tmp_path, cfg.resolved())
    assert summary["stop_reason"] == "solver_failed"
    assert "PIQP status PIQP_MAX_ITER_REACHED after 2 iterations" in summary["stop_detail"]
    assert len(load_run(tmp_path).trials) == 1  # trial 0 kept


def test_a_constrained_run_approaches_its_effort_bound_from_the_linear_models_error(
        tmp_path) -> None:
    # trial 0 (feedback only) needs 81 N m; the bound is 6 N m, far below: the first update
    # is a large step, whose applied input the linear model predicts only roughly; the
    # excess shrinks as the steps do
    data = ex1b({"effort": [6.0, 6.0]})
    data["stop"] = {"tolerance": 1e-4, "max_iterations": 6}
    cfg = config(data, NOILC)
    build_experiment(cfg).loop.run(tmp_path, cfg.resolved())
    excess = [np.abs(t.u).max() - 6.0 for t in load_run(tmp_path).trials[1:]]
    assert all(b < a for a, b in itertools.pairwise(excess))
    assert excess[-1] <= 1e-3


def test_the_safety_gate_finds_nothing_to_clip_in_a_constrained_command(tmp_path) -> None:
    from ilc_pin.session.safety import SafetyGate

    def next_command(constraints: dict | None):
        data = ex1b(constraints or {}, linearize="last_trial")
        if constraints is None:
            del data["learning"]["updates"][0]["constraints"]
        data["stop"] = {"tolerance": 1e-12, "max_iterations": 5}
        data["safety"] = {"effort_max": 6.0, "max_delta": 1e6}
        cfg = config(data, NOILC)
        experiment = build_experiment(cfg)
        out = tmp_path / ("on" if constraints else "off")
        experiment.loop.run(out, cfg.resolved())
        last = load_run(out).trials[-1]
        return SafetyGate(experiment), experiment.loop.next_input([last])[1], last

    gate, u_next, last = next_command({"effort": 6.0})
    assert gate.check(u_next, last, last.u_ff) == []
    assert gate.gate(u_next, last, last.u_ff, clip=True)[1].clipped == []
    gate, u_free, last = next_command(None)  # the unconstrained law's command breaks it
    assert [v.kind for v in gate.check(u_free, last, last.u_ff)] == ["effort", "effort"]


def test_the_urdf_effort_bound_on_a_robot_that_adds_gravity_is_the_gates_joint_torque(
        tmp_path) -> None:
    """Example 1B with gravity in the plane, which the robot adds itself (the learner's
    model has none): `effort: urdf` (x 0.11 = 110 N m) bounds input plus gravity, the
    joint torque the safety gate checks against the same 110 N m, so the gate finds nothing
    in the trials or the next command (with model passes: the gravity of the rows is the
    trial's, the gate's that of the predicted motion, 5e-6 N m apart here); a bound on the
    input alone (`effort: 110`) leaves joint 1's torque at 121 N m, which the gate
    refuses."""
    import pinocchio as pin

    from ilc_pin.session.safety import SafetyGate

    def run(constraints: dict, name: str):
        data = ex1b(constraints, linearize="last_trial")
        data["robot"]["gravity"] = [0.0, -9.81, 0.0]
        data["channel"] = {"type": "torque", "robot_compensates": ["gravity"]}
        data["stop"] = {"tolerance": 1e-12, "max_iterations": 5}
        data["safety"] = {"effort_max": 110.0, "max_delta": 1e6}
        cfg = config(data, NOILC)
        experiment = build_experiment(cfg)
        experiment.loop.run(tmp_path / name, cfg.resolved())
        trials = load_run(tmp_path / name).trials
        model = experiment.robot.model
        data_ = model.createData()
        joint = [t.u + np.array([pin.computeGeneralizedGravity(model, data_, q)
                                 for q in t.q[:-1]]) for t in trials]
        u_next = experiment.loop.next_input([trials[-1]])[1]
        return SafetyGate(experiment), u_next, trials[-1], joint

    gate, u_next, last, joint = run({"effort": "urdf", "effort_factor": 0.11,
                                     "model_passes": 2}, "joint")
    assert gate.check(u_next, last, last.u_ff) == []
    assert gate.gate(u_next, last, last.u_ff, clip=True)[1].clipped == []
    assert all(np.abs(j).max() <= 110.0 + 1e-6 for j in joint[1:])
    assert np.abs(joint[-1][:, 0]).max() > 110.0 - 1e-3  # the bound is active
    gate, u_in, last, joint = run({"effort": 110.0}, "input")
    assert np.abs(last.u).max() <= 110.0 and np.abs(joint[-1]).max() > 120.0
    assert [v.kind for v in gate.check(u_in, last, last.u_ff)] == ["effort"]


def test_the_shipped_constrained_config_converges_within_its_effort_bounds(tmp_path) -> None:
    from pathlib import Path

    from ilc_pin.config.sections import load_config

    cfg = load_config(Path(__file__).parents[1] / "configs/constrained/panda_torque_limited.yaml")
    summary = build_experiment(cfg).loop.run(tmp_path, cfg.resolved())
    assert summary["converged"] and summary["best_J"] < 1e-6
    effort = np.array(cfg.learning.updates[0].constraints.effort)
    for trial in load_run(tmp_path).trials:
        assert np.all(np.abs(trial.u) <= effort)
        assert np.abs(np.diff(trial.u, axis=0)).max() <= 1000.0 * cfg.time.dt


def test_an_effort_bound_of_zero_is_an_error_naming_the_joint() -> None:
    with pytest.raises(ConfigError, match=r"constraints\.effort'.*joint2 is 0 N m"):
        build_experiment(config(ex1b({"effort": [5.0, 0.0]}), NOILC))


def test_a_position_margin_that_leaves_no_range_is_an_error() -> None:
    with pytest.raises(ConfigError, match=r"position_margin'.*leaves no range for joint"):
        build_experiment(config(ex1b({"position_margin": 7.0}), NOILC))


def test_constraints_with_the_lifted_solver_are_an_error() -> None:
    with pytest.raises(ConfigError, match=r"updates\[0\]\.solver'.*use solver: riccati"):
        build_experiment(config(ex1b({"effort": 50.0}, solver="lifted"), NOILC))


def test_with_an_external_robot_every_command_passes_the_gate_unclipped_within_bounds(
        tmp_path) -> None:
    # a planar arm with 20 % more inertia in link 1 than the learner's model plays each
    # command (plant.type: external); the effort bound of joint 2, 90 N m, is below the
    # 99 N m the unconstrained law learns and above trial 0's 29 N m; the gate's effort
    # limit is the same bound. Each step is checked on the learner's model (model_passes),
    # which the gate predicts with: on the linear model alone the gate refuses command 1
    import json

    import yaml

    from ilc_pin.cli import main

    def arm(plant: dict) -> dict:
        return {"robot": {"source": "planar_2link", "gravity": [0.0, 0.0, 0.0]},
                "plant": plant, "time": {"dt": 0.01, "T": 1.0},
                "reference": {"type": "circle", "amplitude": 0.4, "omega": 2 * np.pi,
                              "start": [1.0, -1.0], "at_rest": True},
                "initial_state": {"velocity": "at_rest"},
                "feedback": {"type": "pd", "Kp": 100.0, "Kv": 20.0},
                "learning": {"updates": [{"law": "norm_optimal", "Q": [1.0, 1.0, 0.01, 0.01],
                                          "R": 1.0e-6}]},
                "stop": {"tolerance": 1.0e-9, "max_iterations": 4}}

    true = arm({"type": "torque", "robot": {"source": "planar_2link",
                                            "gravity": [0.0, 0.0, 0.0],
                                            "inertia": [{"link": "link1", "scale": 1.2}]}})
    (tmp_path / "true.yaml").write_text(yaml.safe_dump(true))
    cfg = arm({"type": "external", "external": {"object": "external_robots:SimRobot",
                                                 "options": {"config": str(tmp_path / "true.yaml")}}})
    cfg["learning"]["updates"][0] |= {"constraints": {"effort": [1000.0, 90.0],
                                                      "model_passes": 3},
                                      "linearize": "last_trial"}
    cfg["safety"] = {"effort_max": [1000.0, 90.0]}
    (tmp_path / "learner.yaml").write_text(yaml.safe_dump(cfg))
    out = tmp_path / "run"
    assert main(["run", str(tmp_path / "learner.yaml"), "--out", str(out)]) == 0
    state = json.loads((out / "session.json").read_text())
    assert len(state["commands"]) == 5
    for command in state["commands"]:  # the gate checked each: nothing broken or clipped
        assert command["safety"]["ok"] and command["safety"]["violations"] == []
        assert command["safety"]["clipped"] == []
    trials = load_run(out).trials
    assert np.abs(trials[0].u[:, 1]).max() < 90.0  # trial 0: feedback only
    for trial in trials[1:]:  # what the arm applied, measured, within the bound
        assert np.abs(trial.u[:, 1]).max() <= 90.0
    J = [t.J for t in trials]
    assert J[-1] < 1e-3 * J[0]


def test_a_feedforward_rate_bound_holds_for_the_commanded_feedforward_itself() -> None:
    learner, trial = case()
    rate = tight_bounds(learner, trial).rate
    update = ConstrainedNormOptimal(learner, Q, R, None,
                                    cq.Bounds(rate=rate, feedforward_rate=True))
    du = update.delta(trial)
    assert update.steps == [0]  # PIQP: the active-set method bounds the applied input only
    ff_rate = np.abs(np.diff(trial.u_ff + du, axis=0)) / DT
    assert np.all(ff_rate <= rate * (1 + 1e-9))
    assert np.all(np.abs(predicted(update, trial, du)["rate"]) <= rate + 1e-6)
    # without it the applied input meets the bound and the feedforward need not
    free = ConstrainedNormOptimal(learner, Q, R, None, cq.Bounds(rate=rate))
    assert (np.abs(np.diff(trial.u_ff + free.delta(trial), axis=0)) / DT > rate * 1.01).any()


def test_the_rows_without_the_matrix_are_the_matrixs_rows() -> None:
    """Structure.rows (the active-set path, which never builds the sparse matrices) is
    G z of the matrix the interior-point solver gets, for effort, rate and feedforward
    rate rows."""
    learner, trial = case()
    b = tight_bounds(learner, trial)
    bounds = cq.Bounds(effort=b.effort, rate=b.rate, feedforward_rate=True)
    update = ConstrainedNormOptimal(learner, Q, R, None, bounds)
    lin = Linearizer(learner)(trial)
    st = update._structure(lin, trial)
    assert "m" not in st._built  # not built until asked for
    z = np.random.default_rng(1).normal(size=st.N * st.ns)
    assert st.n_rows == st.G.shape[0] == 3 * st.N * st.nv - 2 * st.nv
    np.testing.assert_allclose(st.rows(z), st.G @ z, rtol=0, atol=1e-12)


def test_the_first_update_starts_from_the_rehearsal_on_the_learners_prediction() -> None:
    """Built with `linearize: prediction`, the constrained update rehearses one update on
    the learner's prediction of trial 0 (here the exact model, so the prediction is trial
    0): the first real update then takes one active-set step instead of the rehearsal's
    18 and reaches the same minimiser; without the rehearsal it takes the 18 itself."""
    cfg = config(ex1b({"effort": [20.0, 20.0]}), NOILC)
    runs = {}
    for name in ("rehearsed", "cold"):
        experiment = build_experiment(cfg, rehearse=name == "rehearsed")
        update = experiment.loop.phases[0].updates[0]
        trial0 = experiment.runner.run(0, experiment.loop.initial_u_ff())
        runs[name] = (update.rehearsal, update.delta(trial0), list(update.steps))
    rehearsal, du, steps = runs["rehearsed"]
    assert rehearsal == 18 and steps == [1]
    assert runs["cold"][0] is None and runs["cold"][2] == [18]
    np.testing.assert_allclose(du, runs["cold"][1], rtol=0, atol=1e-9 * np.abs(du).max())


def test_after_a_rehearsal_that_set_up_piqp_the_first_update_solves_the_real_trials_qp(
        monkeypatch) -> None:
    """The plant is the 10 kg arm, the learner's model the 2 kg one, so the learner's
    prediction of trial 0 is not trial 0. At 6 N m the active-set method gives up on the
    rehearsal and, the interior-point method switched off, leaves PIQP set up with the
    prediction's vectors; the first real update must solve with trial 0's (the same du as
    a law built without the rehearsal)."""
    from ilc_pin.learning.interior_point import InteriorPoint

    monkeypatch.setattr(InteriorPoint, "applies", staticmethod(lambda st, vec: False))
    data = ex1b({"effort": [6.0, 6.0]})
    data["plant"] = {"robot": {"source": "planar_2link_m10"}}
    cfg = config(data, NOILC)
    du = {}
    for name in ("rehearsed", "cold"):
        experiment = build_experiment(cfg, rehearse=name == "rehearsed")
        update = experiment.loop.phases[0].updates[0]
        if name == "rehearsed":
            assert update.rehearsal == 0 and update._qp[3] is not None  # PIQP set up
        update.active_set = False  # PIQP solves both
        trial0 = experiment.runner.run(0, experiment.loop.initial_u_ff())
        du[name] = update.delta(trial0)
        assert update.steps == [0]
    np.testing.assert_allclose(du["rehearsed"], du["cold"], rtol=0,
                               atol=1e-9 * np.abs(du["cold"]).max())


def test_a_step_session_rehearses_only_for_its_first_update(tmp_path) -> None:
    """Each `ilc-pin step` builds the experiment anew, so the rehearsal serves only the
    step that takes the first update: the one after the first command, none before it
    (no update), none once a trial is recorded (its active set is another trial's)."""
    import json
    from types import SimpleNamespace

    import yaml

    from ilc_pin.session.session import Session

    path = tmp_path / "ex1b.yaml"
    path.write_text(yaml.safe_dump(ex1b({"effort": [20.0, 20.0]})))
    folder = tmp_path / "session"

    def rehearsal(session: Session):
        return session.experiment.loop.phases[0].updates[0].rehearsal

    first = Session(path, folder)
    assert rehearsal(first) is None
    first.step()  # the first command: no update yet
    assert rehearsal(Session(path, folder)) == 18  # the next step takes the first update
    state = json.loads((folder / "session.json").read_text())
    recorded = tmp_path / "recorded"
    recorded.mkdir()
    (recorded / "session.json").write_text(json.dumps(state | {"trials": [{"iteration": 0}]}))
    assert Session._first_update_next(SimpleNamespace(dir=recorded)) is False
    assert Session._first_update_next(SimpleNamespace(dir=folder)) is True
