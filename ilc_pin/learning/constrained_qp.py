"""The constrained norm-optimal update as a sparse QP, block-banded in time.

On the linearization of `norm_optimal.py` (dx_{k+1} = A_k dx_k + B_k du_k, dx_0 = 0,
e^{i+1}_k = e^i_k - C_k dx_k) the update du minimises the norm-optimal cost subject to
bounds on what the linear model predicts for the next trial:

    minimise   sum_{k=1}^N ||e_k - C_k dx_k||_Q^2 + sum_{k=0}^{N-1} ||du_k||_R^2 + ||u_k + du_k||_S^2
    subject to dx_{k+1} - A_k dx_k - B_k du_k = 0                  (dynamics, k = 0..N-1)
               |c_k + P du_k + K_k dx_k| <= effort                   (applied input [N m])
               |(c + P du + K dx)_{k+1} - (...)_k| <= rate dT        (its rate, k = 0..N-2)
               q_min <= q_k + dq_k <= q_max,  |v_k + dv_k| <= v_max  (k = 1..N)

c_k: the trial's command P u_ff_k + u_fb_k before saturation; P: the learner's input gain;
K_k = d u_fb / dx: the feedback law's Jacobian. The variables are ordered by stage,
z = [du_0, dx_1, du_1, dx_2, ..., du_{N-1}, dx_N] (stage size nv + nx), so every matrix is
block-banded with O(N (nx + nv)^2) nonzeros (never the dense lifted G_bar), which PIQP's
multistage KKT solver factorises stage by stage. Positions and velocities are bounds on
the variables themselves.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ilc_pin.learning.linearization import Linearization
from ilc_pin.sim.fast import linearize as fast_linearize


@dataclass(frozen=True)
class Bounds:
    """Bounds on the next trial, each (nv,) or None (not bounded).

    effort: |applied input| [N m]; rate: |its rate| [N m/s]; q_min, q_max: joint
    positions [rad] (-inf/inf where a joint has none); v_max: |joint velocity| [rad/s];
    feedforward_rate: with `rate`, bound the commanded feedforward's rate by it as well
    (rows that do not count on the model's prediction of the feedback's reaction)."""

    effort: np.ndarray | None = None
    rate: np.ndarray | None = None
    q_min: np.ndarray | None = None
    q_max: np.ndarray | None = None
    v_max: np.ndarray | None = None
    feedforward_rate: bool = False  # also bound the rate of P (u_ff + du) itself


@dataclass(frozen=True)
class Structure:
    """The trial-independent QP: P (full, symmetric), the dynamics Aeq z = 0 and the
    inequality rows G = [effort rows; rate rows; feedforward rate rows], sparse CSC,
    n = N (nv + nx) variables. The matrices are built when first asked for (only the
    interior-point solver needs them); `rows` gives G z without them."""

    N: int
    nv: int
    nx: int
    effort_rows: int
    rate_rows: int
    ff_rate_rows: int
    #: what the matrices are built from: (lin, Q, R, S, K_x, P_in)
    parts: tuple = field(repr=False, compare=False)
    _built: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def ns(self) -> int:
        return self.nv + self.nx

    @property
    def n_rows(self) -> int:
        """The number of inequality rows of G."""
        return self.effort_rows + self.rate_rows + self.ff_rate_rows

    @property
    def P(self) -> sp.csc_matrix:
        return self._matrices()[0]

    @property
    def Aeq(self) -> sp.csc_matrix:
        return self._matrices()[1]

    @property
    def G(self) -> sp.csc_matrix:
        return self._matrices()[2]

    def _matrices(self) -> tuple[sp.csc_matrix, sp.csc_matrix, sp.csc_matrix]:
        if "m" not in self._built:
            self._built["m"] = _matrices(self)
        return self._built["m"]

    def applied(self, z: np.ndarray) -> np.ndarray:
        """The applied input's change a_k = P du_k + K_k dx_k of z, shape (N, nv)."""
        _, _, _, _, K_x, P_in = self.parts
        w = z.reshape(self.N, self.ns)
        a = w[:, :self.nv] @ P_in.T
        a[1:] += np.einsum("kij,kj->ki", K_x[1:], w[:-1, self.nv:])
        return a

    def rows(self, z: np.ndarray) -> np.ndarray:
        """G z, shape (n_rows,): the applied input's change a (`applied`, effort rows),
        its differences (rate rows) and those of P du_k (feedforward rate rows), from z
        without the matrix."""
        P_in = self.parts[5]
        du = z.reshape(self.N, self.ns)[:, :self.nv]
        a = self.applied(z)
        out = []
        if self.effort_rows:
            out.append(a.ravel())
        if self.rate_rows:
            out.append(np.diff(a, axis=0).ravel())
        if self.ff_rate_rows:
            out.append(np.diff(du @ P_in.T, axis=0).ravel())
        return np.concatenate(out) if out else np.zeros(0)


@dataclass(frozen=True)
class Vectors:
    """The trial's part: linear cost c, bounds l <= G z <= h and x_lb <= z <= x_ub."""

    c: np.ndarray
    l: np.ndarray
    h: np.ndarray
    x_lb: np.ndarray
    x_ub: np.ndarray


class _Coo:
    """Collects blocks (K, r, c) at row/column offsets (K,) into one sparse matrix."""

    def __init__(self) -> None:
        self.rows: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []
        self.vals: list[np.ndarray] = []

    def add(self, r0: np.ndarray, c0: np.ndarray, blocks: np.ndarray) -> None:
        _, r, c = blocks.shape
        self.rows.append((r0[:, None, None] + np.arange(r)[None, :, None]
                          + np.zeros((1, 1, c), int)).ravel())
        self.cols.append((c0[:, None, None] + np.arange(c)[None, None, :]
                          + np.zeros((1, r, 1), int)).ravel())
        self.vals.append(np.ascontiguousarray(blocks).ravel())

    def matrix(self, shape: tuple[int, int]) -> sp.csc_matrix:
        if not self.rows:
            return sp.csc_matrix(shape)
        M = sp.coo_matrix((np.concatenate(self.vals), (np.concatenate(self.rows),
                                                       np.concatenate(self.cols))), shape)
        return M.tocsc()


def structure(lin: Linearization, Q: np.ndarray, R: np.ndarray, S: np.ndarray,
              bounds: Bounds, K_x: np.ndarray, P_in: np.ndarray) -> Structure:
    """K_x: d u_fb / dx_k for k = 0..N-1, shape (N, nv, nx); P_in: input gain (nv, nv)."""
    N, nx, nv = lin.B.shape
    rate = bounds.rate is not None
    ff = rate and bounds.feedforward_rate
    return Structure(N, nv, nx, N * nv if bounds.effort is not None else 0,
                     (N - 1) * nv if rate else 0, (N - 1) * nv if ff else 0,
                     (lin, Q, R, S, K_x, P_in))


def _matrices(st: Structure) -> tuple[sp.csc_matrix, sp.csc_matrix, sp.csc_matrix]:
    """(P, Aeq, G) of `Structure`."""
    lin, Q, R, S, K_x, P_in = st.parts
    A, B, C = lin.A, lin.B, lin.C
    N, nx, nv = B.shape
    ns, k = nv + nx, np.arange(N)
    du, dx = k * ns, k * ns + nv  # columns of du_k and of dx_{k+1}
    n = N * ns
    P = _Coo()
    P.add(du, du, np.broadcast_to(R + S, (N, nv, nv)))
    P.add(dx, dx, np.swapaxes(C[1:], 1, 2) @ Q @ C[1:])
    eq = _Coo()  # row block k: dx_{k+1} - A_k dx_k - B_k du_k
    eq.add(k * nx, dx, np.broadcast_to(np.eye(nx), (N, nx, nx)))
    eq.add(k * nx, du, -B)
    eq.add(k[1:] * nx, dx[:-1], -A[1:])
    U = _Coo()  # row block k: P du_k + K_k dx_k, the applied input's change
    U.add(k * nv, du, np.broadcast_to(P_in, (N, nv, nv)))
    U.add(k[1:] * nv, dx[:-1], K_x[1:])
    Um = U.matrix((N * nv, n))
    rows = []
    if st.effort_rows:
        rows.append(Um)
    if st.rate_rows:
        rows.append((Um[nv:] - Um[:-nv]).tocsc())
    if st.ff_rate_rows:
        F = _Coo()
        F.add(k * nv, du, np.broadcast_to(P_in, (N, nv, nv)))
        Fm = F.matrix((N * nv, n))
        rows.append((Fm[nv:] - Fm[:-nv]).tocsc())
    G = sp.vstack(rows, format="csc") if rows else sp.csc_matrix((0, n))
    return P.matrix((n, n)), eq.matrix((N * nx, n)), G


def vectors(st: Structure, Q: np.ndarray, S: np.ndarray, C: np.ndarray, e: np.ndarray,
            u_ff: np.ndarray, command: np.ndarray, q: np.ndarray, v: np.ndarray,
            bounds: Bounds, dt: float, feedforward: np.ndarray | None = None,
            added: np.ndarray | None = None) -> Vectors:
    """e: e_1..e_N, (N, 2m); u_ff: (N, nv); command: c_k, (N, nv); q, v: the trial's
    joint positions and velocities x_0..x_N, (N+1, nv) each; feedforward: P u_ff_k,
    (N, nv) (needed with `feedforward_rate`); added: a torque the robot adds to the input
    (its gravity along the trial), (N, nv): the effort rows then bound c + a + added."""
    N, nv = st.N, st.nv
    c = np.empty((N, st.ns))
    c[:, :nv] = u_ff @ S.T
    c[:, nv:] = -np.einsum("kji,kj->ki", C[1:], e @ Q.T)
    lo, hi = [], []
    if bounds.effort is not None:
        total = command if added is None else command + added
        lo.append((-bounds.effort - total).ravel())
        hi.append((bounds.effort - total).ravel())
    if bounds.rate is not None:
        step, d = bounds.rate * dt, np.diff(command, axis=0)
        lo.append((-step - d).ravel())
        hi.append((step - d).ravel())
    if st.ff_rate_rows:
        step = bounds.rate * dt  # type: ignore[operator]
        d = np.diff(feedforward, axis=0)
        lo.append((-step - d).ravel())
        hi.append((step - d).ravel())
    x_lb, x_ub = np.full((N, st.ns), -np.inf), np.full((N, st.ns), np.inf)
    if bounds.q_min is not None:
        x_lb[:, nv:2 * nv] = bounds.q_min - q[1:]
    if bounds.q_max is not None:
        x_ub[:, nv:2 * nv] = bounds.q_max - q[1:]
    if bounds.v_max is not None:
        x_lb[:, 2 * nv:] = -bounds.v_max - v[1:]
        x_ub[:, 2 * nv:] = bounds.v_max - v[1:]
    empty = np.zeros(0)
    return Vectors(c.ravel(), np.concatenate(lo) if lo else empty,
                   np.concatenate(hi) if hi else empty, x_lb.ravel(), x_ub.ravel())


def split(st: Structure, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(du (N, nv), dx_1..dx_N (N, nx)) from the QP variable z."""
    w = z.reshape(st.N, st.ns)
    return w[:, :st.nv].copy(), w[:, st.nv:].copy()


def stack(du: np.ndarray, dx: np.ndarray) -> np.ndarray:
    """The QP variable z of (du (N, nv), dx_1..dx_N (N, nx))."""
    return np.hstack([du, dx]).ravel()


def rollout(lin: Linearization, du: np.ndarray) -> np.ndarray:
    """dx_1..dx_N of the linearization driven by du, shape (N, nx); compiled
    (`fast.linearize.lin_rollout`) when available, else `rollout_python`."""
    if fast_linearize.available():
        return fast_linearize.lin_rollout(lin.A, lin.B, du)
    return rollout_python(lin, du)


def rollout_python(lin: Linearization, du: np.ndarray) -> np.ndarray:
    """`rollout` in Python, the reference."""
    dx, out = np.zeros(lin.A.shape[1]), np.empty((lin.N, lin.A.shape[1]))
    for k in range(lin.N):
        dx = lin.A[k] @ dx + lin.B[k] @ du[k]
        out[k] = dx
    return out
