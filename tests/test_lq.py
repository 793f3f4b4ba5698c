"""The time-varying affine LQ solver: the compiled recursion is the Python reference's, and
both give the minimiser of the same problem solved as one linear system."""

from __future__ import annotations

import numpy as np
import pytest

from ilc_pin.learning.lq import lq_python, lq_solve
from ilc_pin.sim.fast import linearize as fast_linearize


def problem(N: int = 30, n: int = 4, m: int = 2):
    rng = np.random.default_rng(3)
    A = 0.4 * rng.normal(size=(N, n, n))
    B = rng.normal(size=(N, n, m))
    c = rng.normal(size=(N, n))
    X = rng.normal(size=(N, n + m, n + m))
    H = X @ np.swapaxes(X, 1, 2) + 0.1 * np.eye(n + m)
    h = rng.normal(size=(N, n + m))
    return A, B, c, H, h, np.eye(n), rng.normal(size=n)


def test_the_lq_minimiser_solves_the_kkt_system_of_the_same_problem() -> None:
    A, B, c, H, h, H_N, h_N = problem()
    N, n, m = B.shape
    x, w = lq_python(A, B, c, H, h, H_N, h_N)
    # variables [w_0, x_1, w_1, x_2, ...]; stage k's cost on (x_k, w_k), x_0 = 0
    nz = N * (n + m)
    col_w = lambda k: k * (n + m)
    col_x = lambda k: (k - 1) * (n + m) + m  # x_k, k >= 1
    P, q = np.zeros((nz, nz)), np.zeros(nz)
    E, d = np.zeros((N * n, nz)), np.zeros(N * n)
    for k in range(N):
        iw = slice(col_w(k), col_w(k) + m)
        P[iw, iw] += H[k, n:, n:]
        q[iw] += h[k, n:]
        if k:
            ix = slice(col_x(k), col_x(k) + n)
            P[ix, ix] += H[k, :n, :n]
            P[iw, ix] += H[k, n:, :n]
            P[ix, iw] += H[k, :n, n:]
            q[ix] += h[k, :n]
            E[k * n:(k + 1) * n, ix] = -A[k]
        E[k * n:(k + 1) * n, slice(col_x(k + 1), col_x(k + 1) + n)] = np.eye(n)
        E[k * n:(k + 1) * n, iw] = -B[k]
        d[k * n:(k + 1) * n] = c[k]
    iN = slice(col_x(N), col_x(N) + n)
    P[iN, iN] += H_N
    q[iN] += h_N
    K = np.block([[P, E.T], [E, np.zeros((N * n, N * n))]])
    sol = np.linalg.solve(K, np.concatenate([-q, d]))[:nz].reshape(N, n + m)
    np.testing.assert_allclose(w, sol[:, :m], rtol=0, atol=1e-9)
    np.testing.assert_allclose(x, sol[:, m:], rtol=0, atol=1e-9)


def test_the_compiled_lq_recursion_is_the_python_reference() -> None:
    if not fast_linearize.available():
        pytest.fail("the compiled module is not available")
    args = problem(200, 9, 3)
    for fast, ref in zip(lq_solve(*args), lq_python(*args)):
        np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
