"""The constrained update's interior-point method (learning/interior_point.py): its
compiled Newton step is the Python reference; it finds PIQP's minimiser with effort and
rate rows (polished to the exact one, or within its tolerance of the optimal cost where
the polish is off); it gives way to PIQP where a position bound it does not carry is
left violated; and a rehearsal by it leaves the first update solving the real trial's
QP."""

from __future__ import annotations

import numpy as np
import pytest
from noilc_helpers import NOILC, config
from test_constrained import Q, R, active_set_solver, case, ex1b, predicted, tight_bounds

from ilc_pin.experiment import build_experiment
from ilc_pin.learning import constrained_qp as cq
from ilc_pin.learning.constrained import ConstrainedNormOptimal
from ilc_pin.learning.interior_point import InteriorPoint, newton_step_python
from ilc_pin.learning.linearization import Linearizer
from ilc_pin.sim.fast import linearize as fast_linearize


def only(kind: str):
    def bounds_of(learner, trial) -> cq.Bounds:
        b = tight_bounds(learner, trial)
        return cq.Bounds(effort=b.effort if "effort" in kind else None,
                         rate=b.rate if "rate" in kind else None)
    return bounds_of


def qp_cost(update: ConstrainedNormOptimal, trial, du: np.ndarray) -> float:
    lin, _, st, _ = update._qp
    vec = update._vectors(st, lin, trial)
    z = cq.stack(du, cq.rollout(lin, du))
    return float(0.5 * z @ (st.P @ z) + vec.c @ z)


def interior(update: ConstrainedNormOptimal, trial) -> InteriorPoint:
    """The interior-point solver `update` will use on `trial` (its linearization frozen
    along the trial, so the solver is kept from update to update)."""
    update.freeze(Linearizer(update.learner)(trial))
    update._structure(update.frozen, trial)
    return update._interior_point(update.frozen, trial)


def solved(bounds: cq.Bounds, learner, trial, by: str, polish: bool = True
           ) -> tuple[np.ndarray, ConstrainedNormOptimal]:
    update = ConstrainedNormOptimal(learner, Q, R, None, bounds, eps=1e-12)
    update.active_set = by == "active set"
    update.interior_point = by != "PIQP"
    ip = None
    if not polish:
        ip = interior(update, trial)
        ip.polishing = False
    du = update.delta(trial)
    assert update.solved_by == [by]
    assert ip is None or update._ip[1] is ip  # the solver set up above solved it
    return du, update


@pytest.mark.parametrize("kind", ["effort", "rate", "effort+rate"])
def test_the_compiled_newton_step_is_the_python_reference(kind: str) -> None:
    assert fast_linearize.available()
    _, _, st, _, model = active_set_solver(only(kind))
    ip = InteriorPoint(model)
    rng = np.random.default_rng(3)
    N, nv, nx = st.N, st.nv, st.nx
    sig = rng.uniform(0.0, 50.0, (2, N, nv))
    sig[1, 0] = 0.0
    gx, ga, gp = rng.normal(size=(N + 1, nx)), rng.normal(size=(N, nv)), rng.normal(size=(N, nv))
    ref = newton_step_python(model.A_cl, model.BP, ip.Hxx, ip.Hwx, ip.Raa, sig, gx, ga, gp)
    out = ip.newton_step(sig, gx, ga, gp, factor=True)
    for o, r in zip(out, ref):
        np.testing.assert_allclose(o, r, rtol=0, atol=1e-10 * np.abs(r).max())
    # the corrector's sweep with the kept gains: other linear terms, the same minimiser
    ga2 = rng.normal(size=(N, nv))
    ref2 = newton_step_python(model.A_cl, model.BP, ip.Hxx, ip.Hwx, ip.Raa, sig, gx, ga2, gp)
    for o, r in zip(ip.newton_step(sig, gx, ga2, gp, factor=False), ref2):
        np.testing.assert_allclose(o, r, rtol=0, atol=1e-10 * np.abs(r).max())


def test_the_newton_step_minimises_its_lq_model() -> None:
    """The Python reference against the LQ model written out: dynamics, the cost's
    blocks, the barrier weights on a_k and on a_k - a_{k-1}: the gradient of the
    Lagrangian vanishes, checked by perturbing the step along random feasible directions
    (the model is quadratic: cost(x + t d) - cost(x) is t^2 times d's curvature)."""
    _, _, st, _, model = active_set_solver(only("rate"), N=12)
    ip = InteriorPoint(model)
    rng = np.random.default_rng(5)
    N, nv = st.N, st.nv
    sig = rng.uniform(0.0, 5.0, (2, N, nv))
    sig[1, 0] = 0.0
    gx, ga, gp = rng.normal(size=(N + 1, st.nx)), rng.normal(size=(N, nv)), rng.normal(size=(N, nv))
    gp[0] = 0.0

    def cost(a: np.ndarray) -> float:
        x = np.zeros(st.nx)
        total = 0.0
        for k in range(N):
            prev = a[k - 1] if k else np.zeros(nv)
            total += 0.5 * x @ ip.Hxx[k] @ x + a[k] @ ip.Hwx[k] @ x + 0.5 * a[k] @ ip.Raa @ a[k]
            total += 0.5 * np.sum(sig[0, k] * a[k] ** 2 + sig[1, k] * (a[k] - prev) ** 2)
            total += gx[k] @ x + ga[k] @ a[k] + gp[k] @ prev
            x = model.A_cl[k] @ x + model.BP[k] @ a[k]
        return total + 0.5 * x @ ip.Hxx[N] @ x + gx[N] @ x

    _, a = newton_step_python(model.A_cl, model.BP, ip.Hxx, ip.Hwx, ip.Raa, sig, gx, ga, gp)
    best = cost(a)
    for _ in range(5):
        d = rng.normal(size=a.shape)
        for t in (1e-3, -1e-3):
            assert cost(a + t * d) > best
        # no first-order term: the two sides differ by far less than either's rise
        up, down = cost(a + 1e-4 * d) - best, cost(a - 1e-4 * d) - best
        assert abs(up - down) < 1e-6 * max(up, down)


@pytest.mark.parametrize("kind", ["effort", "rate", "effort+rate"])
def test_the_interior_point_method_finds_piqps_minimiser(kind: str) -> None:
    learner, trial = case()
    bounds = only(kind)(learner, trial)
    ref, piqp = solved(bounds, learner, trial, "PIQP")
    du, update = solved(bounds, learner, trial, "interior point")
    assert update._ip[1].polishing  # polished: the active-set step on its active rows
    np.testing.assert_allclose(du, ref, rtol=0, atol=1e-7 * np.abs(ref).max())
    # unpolished: within its tolerance of the optimal cost, every bound met
    rough, rough_update = solved(bounds, learner, trial, "interior point", polish=False)
    c0, c_ref = qp_cost(piqp, trial, np.zeros_like(ref)), qp_cost(piqp, trial, ref)
    gap = (qp_cost(piqp, trial, rough) - c_ref) / (c0 - c_ref)
    assert -1e-9 < gap < 1e-6
    p = predicted(rough_update, trial, rough)
    if bounds.effort is not None:
        assert np.all(np.abs(p["u"]) <= bounds.effort * (1 + 1e-9))
        assert np.isclose(np.abs(p["u"]).max(0), bounds.effort, rtol=1e-6).any()
    if bounds.rate is not None:
        assert np.all(np.abs(p["rate"]) <= bounds.rate * (1 + 1e-9))
        assert np.isclose(np.abs(p["rate"]).max(0), bounds.rate, rtol=1e-6).any()


def test_without_its_correctors_and_warm_start_it_finds_the_same_minimiser() -> None:
    learner, trial = case()
    bounds = only("rate")(learner, trial)
    du, update = solved(bounds, learner, trial, "interior point")
    plain = ConstrainedNormOptimal(learner, Q, R, None, bounds)
    plain.active_set = False
    plain.warm_start = False
    interior(plain, trial).correctors = 0
    np.testing.assert_allclose(plain.delta(trial), du, rtol=0, atol=1e-7 * np.abs(du).max())
    assert plain._ip[1].correctors == 0 and plain.solved_by == ["interior point"]
    # warm-started from its own multipliers the same QP takes fewer iterations
    update.delta(trial)
    assert update.iterations[1] < update.iterations[0]


def test_a_position_bound_it_leaves_violated_is_piqps() -> None:
    """The interior-point method carries the effort and rate rows only: where its
    solution breaks a position bound, PIQP solves this update and the later ones."""
    learner, trial = case()
    b = tight_bounds(learner, trial)
    free, _ = solved(cq.Bounds(rate=b.rate), learner, trial, "interior point")
    p_free = predicted(ConstrainedNormOptimal(learner, Q, R, None, cq.Bounds()), trial, free)
    q_max = p_free["q"].max(0) - 0.02  # below what the rate-bound minimiser reaches
    bounds = cq.Bounds(rate=b.rate, q_max=q_max, q_min=np.full(2, -10.0))
    update = ConstrainedNormOptimal(learner, Q, R, None, bounds)
    update.active_set = False
    du = update.delta(trial)
    assert update.solved_by == ["PIQP"] and not update.interior_point
    p = predicted(update, trial, du)
    assert np.all(p["q"] <= q_max + 1e-6)
    assert np.all(np.abs(p["rate"]) <= b.rate * (1 + 1e-6))


def test_after_a_rehearsal_by_the_interior_point_method_the_first_update_solves_the_real_trials_qp(
        ) -> None:
    """The 10 kg arm learned by the 2 kg model with a rate bound: after the rehearsal (on
    the model's prediction of trial 0, not trial 0) the first real update must reach
    trial 0's minimiser (the same du as a law built without the rehearsal)."""
    data = ex1b({"effort": None, "rate": [300.0, 300.0]})
    data["plant"] = {"robot": {"source": "planar_2link_m10"}}
    cfg = config(data, NOILC)
    du, by = {}, {}
    for name in ("rehearsed", "cold"):
        experiment = build_experiment(cfg, rehearse=name == "rehearsed")
        update = experiment.loop.phases[0].updates[0]
        update.active_set = False
        if name == "rehearsed":
            assert update.rehearsed_by in ("active set", "interior point")
        trial0 = experiment.runner.run(0, experiment.loop.initial_u_ff())
        du[name], by[name] = update.delta(trial0), update.solved_by
    assert by["rehearsed"] == by["cold"] == ["interior point"]
    np.testing.assert_allclose(du["rehearsed"], du["cold"], rtol=0,
                               atol=1e-7 * np.abs(du["cold"]).max())


def test_where_it_does_not_converge_piqp_solves_this_and_the_later_updates() -> None:
    learner, trial = case()
    bounds = only("rate")(learner, trial)
    ref, _ = solved(bounds, learner, trial, "PIQP")
    update = ConstrainedNormOptimal(learner, Q, R, None, bounds, eps=1e-12)
    update.active_set = False
    interior(update, trial).max_iter = 2  # too few
    du = update.delta(trial)
    assert update.solved_by == ["PIQP"] and not update.interior_point
    np.testing.assert_allclose(du, ref, rtol=0, atol=1e-9 * np.abs(ref).max())
    update.delta(trial)
    assert update.solved_by == ["PIQP", "PIQP"]
