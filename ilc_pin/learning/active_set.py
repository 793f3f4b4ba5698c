"""The constrained update's QP by a primal-dual active-set method whose every step is one
Riccati recursion (`lq.py`), warm-started from the last update's active set.

The effort and rate bounds are bounds on the applied input's change a_k = P du_k + K_k dx_k
(`constrained_qp.py`). For a guess W of the active rows (each at its upper or lower bound)
the QP with those rows as equalities is an LQ problem once the fixed parts of a are
eliminated: with a_k the input (du_k = P^-1 (a_k - K_k dx_k)) and, when there is a rate
bound, the state x_k = (dx_k, a_{k-1}) augmented by the last input,

    a_kj = bound - c_kj                          (effort row (k, j) in W)
    a_kj = a_{k-1,j} + bound dT - (c_kj - c_{k-1,j})   (rate row (k-1, j) in W)
    a_kj = w_kj                                  (free)

which one Riccati recursion solves in O(N (nx + 2 nv)^3). It is compiled
(`fast.linearize.box_lq`), which builds each stage's matrices itself; after an update's
first step it recomputes only the stages up to the last one whose fixed inputs changed
(the recursion runs backwards, so the later stages' gains still hold). Without the
compiled module, `equality_qp_python` builds the matrices for `lq.lq_solve` (the
reference). A run of rate rows in W that holds one effort row fixes every input of the
run (from that row along the run); a run that would link two effort rows loses its rate
rows (`repaired`).

The multipliers of the rows in W follow from the gradient g of the cost in a: mu_W = -g_W
with effort rows alone, else by a sparse least-squares solve. The compiled step takes g
from the recursion's costates, lam_{k+1} = dV_{k+1}/d dx_{k+1} (by the envelope theorem,
the adjoint with the inputs held); the reference runs the adjoint sweep `gradient`.

Then (Hintermueller, Ito and Kunisch's primal-dual active-set step) W becomes the rows of
W whose multiplier has the right sign plus the rows the solution violates (once a W
recurs, a cycle, the violated rows are added first and the wrong-signed dropped only when
none is violated; a second cycle ends the method); when W no longer changes, the solution
meets every bound and every multiplier has its sign: it is the QP's minimiser
(the KKT conditions hold; the QP is convex).

Not handled here (`solve` returns None and the caller falls back to the interior-point
method of `interior_point.py`, then PIQP): a violated position or velocity bound (a state
constraint), an input gain P that is not invertible, rows on the feedforward alone
(`feedforward_rate`, never tried), and no convergence within `max_iter` steps or no
progress (the number of rows that break the KKT conditions, violated outside W or of the
wrong sign in it, not falling below its least for 4 steps): measured, the rate case of
`benchmarks/constrained_update.py` (the step oscillates) and effort with rate bounds on
the Panda (a cycle near the solution). The interior-point method also polishes its
solution with a few of these steps from the rows it holds at a bound.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from ilc_pin.learning import constrained_qp as cq
from ilc_pin.learning.linearization import Linearization
from ilc_pin.learning.lq import lq_solve
from ilc_pin.sim.fast import linearize as fast_linearize

log = logging.getLogger(__name__)


@dataclass
class Result:
    """z: the QP variable (constrained_qp.stack order); W: the active rows of G, +1 at the
    upper bound, -1 at the lower, 0 free, shape (rows,); steps: Riccati solves taken."""

    z: np.ndarray
    W: np.ndarray
    steps: int


class ActiveSet:
    """The active-set solver of one QP structure (one linearization and its weights).

    lin: the linearization; K_x: d u_fb / dx_k, (N, nv, nx); P_in: input gain (nv, nv);
    Q, R, S: the norm-optimal weights; st: the structure of `constrained_qp.structure`."""

    def __init__(self, st: cq.Structure, lin: Linearization, K_x: np.ndarray,
                 P_in: np.ndarray, Q: np.ndarray, R: np.ndarray, S: np.ndarray,
                 tol: float = 1e-9, max_iter: int = 30) -> None:
        N, nv = st.N, st.nv
        self.st, self.tol, self.max_iter = st, tol, max_iter
        self.rate = st.rate_rows > 0
        self.effort = st.effort_rows > 0
        self.Pinv = np.linalg.inv(P_in)
        self.RS = R + S
        self.A, self.B = lin.A, lin.B
        self.K = K_x.copy()
        self.K[0] = 0.0  # dx_0 = 0
        self.BP = self.B @ self.Pinv  # (N, nx, nv)
        self.A_cl = self.A - self.BP @ self.K  # dx_{k+1} in (dx_k, a_k)
        self.CQC = np.swapaxes(lin.C, 1, 2) @ Q @ lin.C  # (N+1, nx, nx)
        # the rows of G in a: effort rows a_k, rate rows a_{k+1} - a_k
        I = sp.eye(N * nv, format="csr")
        D = (I[nv:] - I[:-nv]).tocsr()
        self.Ga = sp.vstack([m for m, on in ((I, self.effort), (D, self.rate)) if on],
                            format="csr")
        self.W: np.ndarray | None = None  # the last update's active set
        self.use_fast = True  # the compiled step (fast.linearize.box_lq) when available
        self._work: np.ndarray | None = None  # its recursion's store
        #: the (free, chained, f) inputs of the store's last step in this solve, or None
        self._last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.warm = True  # start from it (else from the rows z0 violates)

    # ---- the outer loop ---------------------------------------------------------------
    def solve(self, vec: cq.Vectors, z0: np.ndarray, start: np.ndarray | None = None,
              max_iter: int | None = None) -> Result | None:
        """The QP's minimiser for the trial's vectors, starting from `start` (an active
        set) if given, else from the last update's active set (`warm`), else from the rows
        the unconstrained z0 violates; None where this method does not apply (module doc)
        or does not converge within max_iter steps (None: `max_iter`)."""
        W = start if start is not None else self.W if self.W is not None and self.warm \
            else self.violated(self.applied(z0), vec, np.zeros(len(vec.l), np.int8))
        seen, careful, changes = set(), False, []
        self._last = None  # a new trial's vectors: the first step recomputes every stage
        for step in range(1, (self.max_iter if max_iter is None else max_iter) + 1):
            W = self.repaired(W)
            sol = self.equality_qp(W, vec)
            if sol is None:
                return None
            z, a, grad = sol
            mu = self.multipliers(W, grad)
            keep = np.where(W * mu >= -self.tol * max(1.0, np.abs(mu).max(initial=0.0)), W, 0)
            g = self.Ga @ a.ravel()
            new = self.violated(g, vec, W if careful else keep)
            if careful and np.array_equal(new, W):
                new = keep  # nothing violated: now drop the rows of the wrong sign
            if np.array_equal(new, W):
                if not self.states_within(z, vec):
                    return None
                self.W = W
                return Result(z, W, step)
            if new.tobytes() in seen:  # a cycle: from now on add first, drop only then
                if careful:
                    break  # and again
                careful = True
            seen.add(new.tobytes())
            # the KKT conditions' violations: rows violated outside W, of the wrong sign in it
            changes.append(int(np.count_nonzero(self.violated(g, vec, W) != W)
                               + np.count_nonzero(keep != W)))
            if len(changes) > 4 and min(changes[-4:]) >= min(changes[:-4]):
                break  # no progress
            W = new
        log.info("active set: no convergence in %d steps", step)
        return None

    def applied(self, z: np.ndarray) -> np.ndarray:
        """G z: the rows' values (a and its differences) of z."""
        return self.st.rows(z)

    def violated(self, g: np.ndarray, vec: cq.Vectors, W: np.ndarray) -> np.ndarray:
        """W plus the rows outside [l, h] by more than tol (at the side they leave)."""
        out = W.copy()
        out[(W == 0) & (g > vec.h + self.tol)] = 1
        out[(W == 0) & (g < vec.l - self.tol)] = -1
        return out

    def states_within(self, z: np.ndarray, vec: cq.Vectors) -> bool:
        return bool(np.all(z <= vec.x_ub + self.tol) and np.all(z >= vec.x_lb - self.tol))

    # ---- one step: the QP with W as equalities ------------------------------------------
    def equality_qp(self, W: np.ndarray, vec: cq.Vectors
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(z, a, g) of the QP with the rows of W as equalities: a, the applied inputs'
        change, and g, the gradient of the cost in a (`gradient`), each (N, nv); None if
        a joint's input is fixed twice or a step's Hessian is not positive definite.
        Compiled (`fast.linearize.box_lq`) when available, else `equality_qp_python`."""
        fixed = self.fixed_inputs(W, vec)
        if fixed is None:
            return None
        if self.use_fast and fast_linearize.available():
            const, chained, f = fixed
            st = self.st
            cv = vec.c.reshape(st.N, st.ns)
            masks = (~(const | chained), chained, f)
            if self._work is None:
                self._work = fast_linearize.box_lq_work(st.N, st.nx, st.nv, self.rate)
            start = None  # the stages whose inputs changed since the last step, at most
            if self._last is not None:
                changed = np.flatnonzero(np.any(
                    (masks[0] != self._last[0]) | (masks[1] != self._last[1])
                    | (masks[2] != self._last[2]), axis=1))
                start = int(changed.max()) if len(changed) else 0
            self._last = None  # until this step has filled the store
            try:
                dx, a, du, g = fast_linearize.box_lq(
                    self.A_cl, self.BP, self.K, self.Pinv, self.RS, self.CQC, cv[:, :st.nv],
                    cv[:, st.nv:], masks[0].astype(float), chained.astype(float), f,
                    self.rate, self._work, start)
            except np.linalg.LinAlgError:
                return None
            self._last = masks
            return cq.stack(du, dx), a, g
        sol = self.equality_qp_python(fixed, vec)
        if sol is None:
            return None
        z, a = sol
        return z, a, self.gradient(z, vec)

    def equality_qp_python(self, fixed: tuple[np.ndarray, np.ndarray, np.ndarray],
                           vec: cq.Vectors) -> tuple[np.ndarray, np.ndarray] | None:
        """(z, a) of the QP with the inputs `fixed` (`fixed_inputs`) by `lq.lq_solve`,
        a: (N, nv); None if a step's Hessian is not positive definite."""
        st = self.st
        N, nv, nx = st.N, st.nv, st.nx
        fixed_e, fixed_r, f = fixed
        free = ~(fixed_e | fixed_r)
        nr = nv if self.rate else 0
        n = nx + nr
        Pinv, Fm = self.Pinv, free.astype(float)
        # du_k = M_k [x_k; w_k] + m0_k
        M = np.zeros((N, nv, n + nv))
        M[:, :, :nx] = -Pinv @ self.K
        if nr:
            M[:, :, nx:n] = Pinv[None] * fixed_r[:, None, :]
        M[:, :, n:] = Pinv[None] * Fm[:, None, :]
        m0 = f @ Pinv.T
        A = np.zeros((N, n, n))
        A[:, :nx, :nx] = self.A_cl
        Bh = np.zeros((N, n, nv))
        Bh[:, :nx] = self.BP * Fm[:, None, :]
        c = np.zeros((N, n))
        c[:, :nx] = np.einsum("kij,kj->ki", self.BP, f)
        if nr:
            A[:, :nx, nx:] = self.BP * fixed_r[:, None, :]
            idx = np.arange(nv)
            A[:, nx + idx, nx + idx] = fixed_r
            Bh[:, nx + idx, idx] = Fm
            c[:, nx:] = f
        cv = vec.c.reshape(N, st.ns)
        su, qx = cv[:, :nv], cv[:, nv:]  # S u_k; -C_{k+1}^T Q e_{k+1}
        H = np.swapaxes(M, 1, 2) @ self.RS @ M
        H[1:, :nx, :nx] += self.CQC[1:N]
        idx = np.arange(nv)
        H[:, n + idx, n + idx] += 1.0 - Fm  # w_kj of a fixed input: no effect, held at 0
        h = np.einsum("kji,kj->ki", M, m0 @ self.RS.T + su)
        h[1:, :nx] += qx[:-1]
        H_N = np.zeros((n, n))
        H_N[:nx, :nx] = self.CQC[N]
        h_N = np.zeros(n)
        h_N[:nx] = qx[-1]
        try:
            x, w = lq_solve(A, B=Bh, c=c, H=H, h=h, H_N=H_N, h_N=h_N)
        except np.linalg.LinAlgError:
            return None
        dx = x[:, :nx]
        a = free * w + f
        if nr:
            a[1:] += fixed_r[1:] * x[:-1, nx:]
        dx_prev = np.vstack([np.zeros((1, nx)), dx[:-1]])
        du = (a - np.einsum("kij,kj->ki", self.K, dx_prev)) @ Pinv.T
        return cq.stack(du, dx), a

    def repaired(self, W: np.ndarray) -> np.ndarray:
        """W without the rate rows of every run of them that links two inputs fixed by
        effort rows (those rows are then constants: W cannot hold both)."""
        st = self.st
        if not (self.rate and self.effort):
            return W
        N, nv = st.N, st.nv
        const = W[:st.effort_rows].reshape(N, nv) != 0
        wr = W[st.effort_rows:].reshape(N - 1, nv) != 0
        out = W.copy()
        rate = out[st.effort_rows:].reshape(N - 1, nv)
        for j in np.flatnonzero((const[1:] & wr).any(0) | (const[:-1] & wr).any(0)):
            edges = np.diff(np.concatenate([[0], wr[:, j].astype(int), [0]]))
            for k0, k1 in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
                if const[k0:k1 + 1, j].sum() > 1:
                    rate[k0:k1, j] = 0
        return out

    def fixed_inputs(self, W: np.ndarray, vec: cq.Vectors
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Which inputs a_kj the rows of W fix, each (N, nv): `const` (a_kj = f_kj),
        `chained` (a_kj = a_{k-1,j} + f_kj, by the rate row (k-1, j)), and f. A run of rate
        rows that contains an effort row fixes every input of the run to a constant (from
        that row along the run, both ways); None if a run holds two effort rows."""
        st = self.st
        N, nv = st.N, st.nv
        bound = np.where(W > 0, vec.h, vec.l)
        const = np.zeros((N, nv), bool)
        f = np.zeros((N, nv))
        if self.effort:
            const = W[:st.effort_rows].reshape(N, nv) != 0
            f[const] = bound[:st.effort_rows].reshape(N, nv)[const]
        chained = np.zeros((N, nv), bool)
        if not self.rate:
            return const, chained, f
        wr = W[st.effort_rows:].reshape(N - 1, nv) != 0
        step = bound[st.effort_rows:].reshape(N - 1, nv)
        chained[1:] = wr
        f[1:][wr] = step[wr]
        for j in np.flatnonzero((const[1:] & wr).any(0) | (const[:-1] & wr).any(0)):
            edges = np.diff(np.concatenate([[0], wr[:, j].astype(int), [0]]))
            for k0, k1 in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
                run = np.arange(k0, k1 + 1)  # the inputs the rate rows k0..k1-1 link
                pinned = run[const[run, j]]
                if len(pinned) == 0:
                    continue
                if len(pinned) > 1:
                    return None  # `repaired` leaves none
                ke = pinned[0]
                f[ke, j] = bound[ke * nv + j]  # the effort row's (the rate row's was put there)
                for s in range(ke + 1, k1 + 1):
                    f[s, j] = f[s - 1, j] + step[s - 1, j]
                for s in range(ke - 1, k0 - 1, -1):
                    f[s, j] = f[s + 1, j] - step[s, j]
                const[run, j], chained[run, j] = True, False
        return const, chained, f

    def multipliers(self, W: np.ndarray, g: np.ndarray) -> np.ndarray:
        """The multipliers mu of the rows of W (0 elsewhere), shape (rows,), from the
        gradient g (N, nv) of the cost in a: g + Ga_W^T mu_W = 0 (least squares; with
        effort rows alone Ga is the identity and mu_W = -g_W)."""
        rows = np.flatnonzero(W)
        mu = np.zeros(len(W))
        if len(rows) and not self.rate:
            mu[rows] = -g.ravel()[rows]
        elif len(rows):
            Gt = self.Ga[rows].T.tocsc()
            mu[rows] = spsolve((Gt.T @ Gt).tocsc(), -(Gt.T @ g.ravel()))
        return mu

    def gradient(self, z: np.ndarray, vec: cq.Vectors) -> np.ndarray:
        """d cost / d a_k with the inputs a independent (the dynamics in a,
        dx_{k+1} = (A_k - B_k P^-1 K_k) dx_k + B_k P^-1 a_k), shape (N, nv), by the adjoint
        sweep: g_k = P^-T (y_k + B_k^T lam_{k+1}), y_k = RS du_k + S u_k, and
        lam_k = CQC_k dx_k + q_k - K_k^T P^-T y_k + A_cl_k^T lam_{k+1}."""
        st = self.st
        du, dx = cq.split(st, z)
        cv = vec.c.reshape(st.N, st.ns)
        y = du @ self.RS.T + cv[:, :st.nv]  # d cost / d du_k, direct
        # lam_{k+1} = d cost / d dx_{k+1}: CQC dx + q + K^T (-P^-T y_{k+1}) + A_cl^T lam_{k+2}
        r = np.einsum("kij,kj->ki", self.CQC[1:], dx) + cv[:, st.nv:]
        r[:-1] -= np.einsum("kji,kj->ki", self.K[1:], y[1:] @ self.Pinv)
        lam = np.empty_like(dx)
        nxt = np.zeros(st.nx)
        for k in range(st.N - 1, -1, -1):
            nxt = r[k] + (self.A_cl[k + 1].T @ nxt if k + 1 < st.N else 0.0)
            lam[k] = nxt
        return (y + np.einsum("kji,kj->ki", self.B, lam)) @ self.Pinv
