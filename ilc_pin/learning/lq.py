"""The time-varying affine LQ problem and its Riccati solution (the inner solve of the
constrained update's active-set method, `active_set.py`):

    minimise   sum_{k=0}^{N-1} 1/2 [x_k; w_k]^T H_k [x_k; w_k] + h_k^T [x_k; w_k]
               + 1/2 x_N^T H_N x_N + h_N^T x_N
    subject to x_{k+1} = A_k x_k + B_k w_k + c_k,   x_0 = 0

with H_k = [[Hxx, Hxw], [Hwx, Hww]] positive semidefinite and Hww + B^T P B positive
definite. Backward: P_N = H_N, p_N = h_N and, with the Q-function of stage k,

    Qxx = Hxx + A^T P A,  Qwx = Hwx + B^T P A,  Qww = Hww + B^T P B,
    qx = hx + A^T (p + P c),  qw = hw + B^T (p + P c),
    w_k = -Qww^-1 (Qwx x_k + qw),  P_k = Qxx - Qwx^T Qww^-1 Qwx,  p_k = qx - Qwx^T Qww^-1 qw,

then forward from x_0 = 0. O(N (n + m)^3). Compiled in `ilc_pin.sim.fast.linearize` when
available; `lq_python` is the reference.
"""

from __future__ import annotations

import numpy as np

from ilc_pin.sim.fast import linearize as fast_linearize


def lq_solve(A: np.ndarray, B: np.ndarray, c: np.ndarray, H: np.ndarray, h: np.ndarray,
             H_N: np.ndarray, h_N: np.ndarray,
             use_fast: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """`lq_python`, compiled when available."""
    if use_fast and fast_linearize.available():
        return fast_linearize.lq(A, B, c, H, h, H_N, h_N)
    return lq_python(A, B, c, H, h, H_N, h_N)


def lq_python(A: np.ndarray, B: np.ndarray, c: np.ndarray, H: np.ndarray, h: np.ndarray,
              H_N: np.ndarray, h_N: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The minimiser: states x_1..x_N, shape (N, n), and inputs w_0..w_{N-1}, (N, m).
    A: (N, n, n); B: (N, n, m); c: (N, n); H: (N, n+m, n+m); h: (N, n+m); H_N: (n, n);
    h_N: (n,). Raises numpy.linalg.LinAlgError if a Qww is not positive definite."""
    N, n, m = B.shape
    K, kff = np.empty((N, m, n)), np.empty((N, m))
    P, p = H_N, h_N
    for k in range(N - 1, -1, -1):
        Ak, Bk = A[k], B[k]
        PA, PB = P @ Ak, P @ Bk
        pc = p + P @ c[k]
        Qxx = H[k, :n, :n] + Ak.T @ PA
        Qwx = H[k, n:, :n] + Bk.T @ PA
        Qww = H[k, n:, n:] + Bk.T @ PB
        L = np.linalg.cholesky(Qww)
        G = np.linalg.solve(L.T, np.linalg.solve(L, np.column_stack([Qwx, h[k, n:] + Bk.T @ pc])))
        K[k], kff[k] = -G[:, :n], -G[:, n]
        P = Qxx - Qwx.T @ G[:, :n]
        P = 0.5 * (P + P.T)
        p = h[k, :n] + Ak.T @ pc - Qwx.T @ G[:, n]
    x, w = np.empty((N, n)), np.empty((N, m))
    xk = np.zeros(n)
    for k in range(N):
        w[k] = K[k] @ xk + kff[k]
        xk = A[k] @ xk + B[k] @ w[k] + c[k]
        x[k] = xk
    return x, w
