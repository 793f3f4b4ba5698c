"""The constrained update's QP by a primal-dual interior-point method whose Newton step is
one Riccati recursion: for rate bounds, where the active-set method (`active_set.py`) does
not converge.

The variables are those of the active-set method: the applied inputs' change a_k (the
input of an LQ problem) and dx_k, with the dynamics dx_{k+1} = A_cl_k dx_k + BP_k a_k
(`ActiveSet`: A_cl = A - B P^-1 K, BP = B P^-1) and the cost of `constrained_qp.py` in
(dx_k, a_k) through du_k = P^-1 (a_k - K_k dx_k). The rows are the effort rows a_k and the
rate rows a_{k+1} - a_k, each two-sided, l <= r <= h; each is scaled by its half width
w = (h - l) / 2, so that every scaled bound is a unit apart from the other.

Mehrotra's predictor-corrector method (Nocedal and Wright, Numerical Optimization, 2nd
ed., section 16.6) on the slacks s_u = h - r, s_l = r - l >= 0 and their multipliers
lam_u, lam_l >= 0: each iteration eliminates the slacks and multipliers from the Newton
system of the KKT conditions, which leaves an LQ problem in (dx, a) whose stage cost gains
the barrier weights sig = lam_u / s_u + lam_l / s_l on each row (on a_k, and on
a_k - a_{k-1} through the state (dx_k, a_{k-1})). `fast.linearize.ipm_lq` solves it: one
factorization per iteration, its gains reused for the corrector (the same weights, other
linear terms). `newton_step_python` is the reference.

Start: a from the unconstrained update z0 (where the cost's gradient is zero), the slacks
at least 1 (scaled) and the multipliers at `lam0`, or the last update's where there is one
(`warm`). The KKT conditions are linear but for the complementarity, so after a step of
length alpha the residuals of stationarity and of the rows are (1 - alpha) times what they
were: the stationarity residual is tracked as that product times its value at the start
(the rows' multipliers' gradient there). It stops when the mean complementarity
s^T lam / (2 rows), the largest row residual and the tracked stationarity residual are
each below `tol`, then checks the rows and the position and velocity bounds on the
solution (those are left to PIQP: a solution beyond them returns None, as does a failed
factorization or no convergence within `max_iter` iterations).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from ilc_pin.learning import constrained_qp as cq
from ilc_pin.learning.active_set import ActiveSet
from ilc_pin.sim.fast import linearize as fast_linearize

log = logging.getLogger(__name__)


@dataclass
class Result:
    """z: the QP variable (constrained_qp.stack order); iterations: Newton steps taken;
    polished: z is the active-set step's on the interior point's active rows (`polish`)."""

    z: np.ndarray
    iterations: int
    polished: bool = False


class InteriorPoint:
    """The interior-point solver of one QP structure: the reduced model of `model` (an
    `ActiveSet` of the same structure: A_cl, BP, K, Pinv, RS, CQC). tol: the scaled
    residuals at the end; max_iter: Newton steps at most."""

    def __init__(self, model: ActiveSet, tol: float = 1e-10, max_iter: int = 60,
                 lam0: float = 1.0) -> None:
        self.m, self.st = model, model.st
        self.tol, self.max_iter, self.lam0 = tol, max_iter, lam0
        #: Gondzio's centrality correctors per iteration at most (each one more sweep
        #: with the iteration's gains)
        self.correctors = 1
        #: the scaled slack below which `polish` takes a row as active, and its steps
        self.polish_slack, self.polish_steps = 1e-6, 10
        #: try `polish` (until it fails once)
        self.polishing = True
        st = self.st
        self.effort, self.rate = st.effort_rows > 0, st.rate_rows > 0
        self.use_fast = True
        self._work = fast_linearize.ipm_lq_work(st.N, st.nx, st.nv)
        # the cost's blocks in (dx_k, a_k), the same every iteration and update:
        # du = P^-1 (a - K dx), so Raa = P^-T RS P^-1, Hwx = -Raa K, Hxx = K^T Raa K + CQC
        self.Raa = model.Pinv.T @ model.RS @ model.Pinv
        self.Hwx = -self.Raa @ model.K
        self.Hxx = model.CQC.copy()
        self.Hxx[0] = 0.0
        self.Hxx[:-1] += np.swapaxes(model.K, 1, 2) @ self.Raa @ model.K
        #: the last solution's slacks and multipliers (s_u, s_l, lam_u, lam_l), or None
        self.last: tuple[np.ndarray, ...] | None = None
        self.warm = True

    @staticmethod
    def applies(st: cq.Structure, vec: cq.Vectors) -> bool:
        """Rows on the applied input alone (no feedforward-rate rows), every bound finite
        with l < h."""
        return (not st.ff_rate_rows and st.n_rows > 0 and bool(np.all(np.isfinite(vec.l)))
                and bool(np.all(np.isfinite(vec.h))) and bool(np.all(vec.h > vec.l)))

    # ---- rows and the LQ model's terms ----------------------------------------------
    def rows(self, a: np.ndarray) -> np.ndarray:
        """The rows' values of the applied inputs' change a (N, nv), shape (rows,)."""
        return self.m.Ga @ a.ravel()

    def to_stages(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A per-row vector as (its effort part (N, nv), its rate part by stage (N, nv):
        row (k-1, j) at stage k, stage 0 zero)."""
        st = self.st
        N, nv = st.N, st.nv
        e, r = np.zeros((N, nv)), np.zeros((N, nv))
        i = 0
        if self.effort:
            e, i = v[:N * nv].reshape(N, nv), N * nv
        if self.rate:
            r[1:] = v[i:].reshape(N - 1, nv)
        return e, r

    def row_gradient(self, v: np.ndarray) -> float:
        """max |G^T v| of a per-row vector v (the rows' term of the gradient in a)."""
        return float(np.abs(self.m.Ga.T @ v).max())

    def du(self, dx: np.ndarray, a: np.ndarray) -> np.ndarray:
        """du_k = P^-1 (a_k - K_k dx_k) at (dx_1..dx_N, a), shape (N, nv)."""
        dx_prev = np.vstack([np.zeros((1, self.st.nx)), dx[:-1]])
        return (a - np.matmul(self.m.K, dx_prev[:, :, None])[..., 0]) @ self.m.Pinv.T

    def cost_gradient(self, dx: np.ndarray, a: np.ndarray, vec: cq.Vectors
                      ) -> tuple[np.ndarray, np.ndarray]:
        """(gx (N+1, nx), ga (N, nv)): the cost's gradient in dx_k (k = 0..N) and a_k at
        (dx_1..dx_N, a), the dynamics not eliminated."""
        m, st = self.m, self.st
        N, nv, nx = st.N, st.nv, st.nx
        cv = vec.c.reshape(N, st.ns)
        y = self.du(dx, a) @ m.RS.T + cv[:, :nv]
        ga = y @ m.Pinv
        gx = np.zeros((N + 1, nx))
        gx[:N] = -np.matmul(ga[:, None, :], m.K)[:, 0]
        gx[1:] += np.matmul(m.CQC[1:], dx[:, :, None])[..., 0] + cv[:, nv:]
        return gx, ga

    def newton_step(self, sig: np.ndarray, gx: np.ndarray, ga: np.ndarray, gp: np.ndarray,
                    factor: bool) -> tuple[np.ndarray, np.ndarray]:
        """(d dx (N, nx), d a (N, nv)) of the LQ model (`fast.linearize.ipm_lq`)."""
        m = self.m
        if self.use_fast and fast_linearize.available():
            return fast_linearize.ipm_lq(m.A_cl, m.BP, self.Hxx, self.Hwx, self.Raa, sig, gx,
                                         ga, gp, factor, self._work)
        return newton_step_python(m.A_cl, m.BP, self.Hxx, self.Hwx, self.Raa, sig, gx, ga, gp)

    # ---- the method -----------------------------------------------------------------
    def solve(self, vec: cq.Vectors, z0: np.ndarray) -> Result | None:
        """The QP's minimiser for the trial's vectors from z0, the unconstrained update's
        (module doc); None where this method does not apply or does not converge."""
        if not self.applies(self.st, vec):
            return None
        try:
            return self._solve(vec, z0)
        except np.linalg.LinAlgError as exc:
            log.info("interior point: %s; the interior-point solver PIQP takes over", exc)
            return None

    def _solve(self, vec: cq.Vectors, z0: np.ndarray) -> Result | None:
        m, st = self.m, self.st
        dx = cq.split(st, z0)[1].copy()
        a = st.applied(z0)
        w = (vec.h - vec.l) / 2.0
        lo, hi = vec.l / w, vec.h / w
        r = self.rows(a) / w
        if self.warm and self.last is not None:
            lam_u, lam_l = (np.maximum(x, 1e-8) for x in self.last[2:])
        else:
            lam_u, lam_l = np.full_like(r, self.lam0), np.full_like(r, self.lam0)
        pt = _Point(np.maximum(hi - r, 1.0), np.maximum(r - lo, 1.0), lam_u, lam_l)
        # the stationarity residual at the start: z0's gradient is zero, the rows' term is
        # G^T (lam_u - lam_l) / w (in a)
        theta = self.row_gradient((pt.lam_u - pt.lam_l) / w)
        for it in range(1, self.max_iter + 1):
            gx, ga = self.cost_gradient(dx, a, vec)
            r = self.rows(a) / w
            sig = np.stack(self.to_stages((pt.lam_u / pt.s_u + pt.lam_l / pt.s_l) / w ** 2))
            sys = _Newton(self, pt, r + pt.s_u - hi, -r + pt.s_l + lo, gx, ga, w, sig)
            mu = pt.mu()
            aff = sys.step(pt.s_u * pt.lam_u, pt.s_l * pt.lam_l, True)
            al = pt.max_step(aff)
            mu_aff = pt.moved(al, aff).mu()
            sigma = (mu_aff / mu) ** 3
            rc = (pt.s_u * pt.lam_u + aff.s_u * aff.lam_u - sigma * mu,
                  pt.s_l * pt.lam_l + aff.s_l * aff.lam_l - sigma * mu)
            cor = sys.step(*rc, False)
            al = pt.max_step(cor)
            for _ in range(self.correctors):  # Gondzio's centrality correctors
                longer = min(1.0, 1.5 * al)
                target = sigma * mu
                ahead = pt.moved(longer, cor)
                extra = [np.maximum(np.clip(v, 0.1 * target, 10.0 * target) - v,
                                    -10.0 * target)
                         for v in (ahead.s_u * ahead.lam_u, ahead.s_l * ahead.lam_l)]
                rc2 = (rc[0] - extra[0], rc[1] - extra[1])
                cor2 = sys.step(*rc2, False)
                al2 = pt.max_step(cor2)
                if al2 < al + 0.1 * (longer - al):
                    break
                cor, rc, al = cor2, rc2, al2
            al = min(1.0, 0.995 * al)
            dx += al * cor.ddx
            a += al * cor.da
            pt = pt.moved(al, cor)
            theta *= 1.0 - al
            rp = (1.0 - al) * max(float(np.abs(sys.rp_u).max()), float(np.abs(sys.rp_l).max()))
            if (pt.mu() < self.tol and rp < self.tol
                    and theta < self.tol * max(1.0, self.row_gradient((pt.lam_u - pt.lam_l) / w))):
                break
        else:
            log.info("interior point: no convergence in %d iterations; PIQP takes over",
                     self.max_iter)
            return None
        z = cq.stack(self.du(dx, a), dx)
        g = st.rows(z)
        pad = 1e-9 * np.maximum(1.0, np.abs(vec.h))
        if np.any(g > vec.h + pad) or np.any(g < vec.l - pad) or not m.states_within(z, vec):
            return None
        self.last = (pt.s_u, pt.s_l, pt.lam_u, pt.lam_l)
        polished = self.polish(vec, pt.s_u, pt.s_l) if self.polishing else None
        if polished is None:
            self.polishing = False  # (it fails where the cost is flat: not tried again)
        return Result(z if polished is None else polished, it, polished is not None)

    def polish(self, vec: cq.Vectors, s_u: np.ndarray, s_l: np.ndarray
               ) -> np.ndarray | None:
        """The QP's exact minimiser by at most `polish_steps` steps of the active-set
        method (`ActiveSet.solve`) from the rows the interior point holds at a bound
        (scaled slack below `polish_slack`), or None if it does not converge within them.
        In the directions where only R weighs (R small) the cost is so flat that the
        interior point, within `tol` of the optimal cost, can be 1e-3 of du away from
        the minimiser, and a row with a scaled slack of 1e-4 there still be active."""
        W = np.where(s_u < self.polish_slack, 1, np.where(s_l < self.polish_slack, -1, 0))
        found = self.m.solve(vec, np.zeros(0), W.astype(np.int8), self.polish_steps)
        return None if found is None else found.z


@dataclass(frozen=True)
class _Point:
    """The slacks and multipliers of the scaled rows (upper, lower), each (rows,), or a
    step of them."""

    s_u: np.ndarray
    s_l: np.ndarray
    lam_u: np.ndarray
    lam_l: np.ndarray

    def mu(self) -> float:
        """The mean complementarity."""
        return float(self.s_u @ self.lam_u + self.s_l @ self.lam_l) / (2 * len(self.s_u))

    def moved(self, alpha: float, d: _Step) -> _Point:
        return _Point(self.s_u + alpha * d.s_u, self.s_l + alpha * d.s_l,
                      self.lam_u + alpha * d.lam_u, self.lam_l + alpha * d.lam_l)

    def max_step(self, d: _Step) -> float:
        """The largest alpha in (0, 1] that keeps every slack and multiplier >= 0."""
        out = 1.0
        for x, dx in ((self.s_u, d.s_u), (self.s_l, d.s_l), (self.lam_u, d.lam_u),
                      (self.lam_l, d.lam_l)):
            neg = dx < 0
            if neg.any():
                out = min(out, float(np.min(-x[neg] / dx[neg])))
        return out


@dataclass(frozen=True)
class _Step(_Point):
    """A Newton direction: of the slacks and multipliers, and of dx (N, nx) and a (N, nv)."""

    ddx: np.ndarray = field(default_factory=lambda: np.zeros(0))
    da: np.ndarray = field(default_factory=lambda: np.zeros(0))


@dataclass(frozen=True)
class _Newton:
    """One iteration's Newton system: the point, its row residuals rp_u = r + s_u - h,
    rp_l = -r + s_l + l (scaled), the cost's gradient (gx, ga), the rows' half widths w and
    the barrier weights sig (2, N, nv) of `InteriorPoint.newton_step`; `step` solves it for
    a complementarity right-hand side."""

    ip: InteriorPoint
    pt: _Point
    rp_u: np.ndarray
    rp_l: np.ndarray
    gx: np.ndarray
    ga: np.ndarray
    w: np.ndarray
    sig: np.ndarray

    def step(self, rc_u: np.ndarray, rc_l: np.ndarray, factor: bool) -> _Step:
        """The direction for S lam = rc (each side): the slacks and multipliers
        eliminated, the rest is the LQ model (factor: with new barrier weights)."""
        p, w, ip = self.pt, self.w, self.ip
        S_u, S_l = p.lam_u / p.s_u, p.lam_l / p.s_l
        rho = ((p.lam_u - p.lam_l) + S_u * self.rp_u - rc_u / p.s_u - S_l * self.rp_l
               + rc_l / p.s_l) / w
        re, rr = ip.to_stages(rho)
        ddx, da = ip.newton_step(self.sig, self.gx, self.ga + re + rr, -rr, factor)
        dr = ip.rows(da) / w
        ds_u, ds_l = -self.rp_u - dr, -self.rp_l + dr
        return _Step(ds_u, ds_l, (-rc_u - p.lam_u * ds_u) / p.s_u,
                     (-rc_l - p.lam_l * ds_l) / p.s_l, ddx, da)


def newton_step_python(A_cl: np.ndarray, BP: np.ndarray, Hxx: np.ndarray, Hwx: np.ndarray,
                       Raa: np.ndarray, sig: np.ndarray, gx: np.ndarray, ga: np.ndarray,
                       gp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`fast.linearize.ipm_lq` in Python (the reference, the same arguments but the
    store): the minimiser (d dx_1..dx_N (N, nx), d a (N, nv)) of the LQ model with state
    (dx_k, a_{k-1}). Raises numpy.linalg.LinAlgError if a Qww is not positive definite."""
    N, nx, nv = BP.shape
    Pxx, Pxp, Ppp = Hxx[N].copy(), np.zeros((nx, nv)), np.zeros((nv, nv))
    px, pp = gx[N].copy(), np.zeros(nv)
    gains = []
    for k in range(N - 1, -1, -1):
        A, B = A_cl[k], BP[k]
        se, sr = sig[0, k], sig[1, k]
        T1 = B.T @ Pxx + Pxp.T
        Qxx = Hxx[k] + A.T @ Pxx @ A
        Qwx = Hwx[k] + T1 @ A
        Qww = Raa + np.diag(se + sr) + T1 @ B + B.T @ Pxp + Ppp
        Qwp = -np.diag(sr)
        qw = ga[k] + B.T @ px + pp
        np.linalg.cholesky(Qww)  # raises LinAlgError if not positive definite
        sol = np.linalg.solve(Qww, np.column_stack([Qwx, Qwp, qw]))
        Kx, Kp, kff = -sol[:, :nx], -sol[:, nx:nx + nv], -sol[:, -1]
        gains.append((Kx, Kp, kff))
        px, pp = gx[k] + A.T @ px + Qwx.T @ kff, gp[k] + Qwp.T @ kff
        Pxx = Qxx + Qwx.T @ Kx
        Pxx = 0.5 * (Pxx + Pxx.T)
        Pxp = Qwx.T @ Kp
        Ppp = np.diag(sr) + Qwp.T @ Kp
    x, p = np.zeros(nx), np.zeros(nv)
    dx, a = np.zeros((N, nx)), np.zeros((N, nv))
    for k, (Kx, Kp, kff) in enumerate(reversed(gains)):
        w = Kx @ x + Kp @ p + kff
        x, p = A_cl[k] @ x + BP[k] @ w, w
        dx[k], a[k] = x, w
    return dx, a
