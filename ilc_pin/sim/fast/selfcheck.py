"""Run by the build in a child process: load a freshly built module and check it against
pin's own functions on Pinocchio's sample manipulator (pin.aba for the rollout,
pin.computeABADerivatives and a dense least-squares solve for the linearize module).
Exit 0 if it agrees; any crash stays here.

    python selfcheck.py PATH_TO_MODULE [rollout|linearize]

Self-contained on purpose (numpy and pinocchio only): it must run before ilc_pin trusts
the module, whatever sys.path the parent had.
"""

from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pinocchio as pin


def reference(model: pin.Model, q: np.ndarray, v: np.ndarray, u: np.ndarray, F: np.ndarray,
              h: float) -> tuple[np.ndarray, np.ndarray]:
    """Textbook RK4 of q_dot = v, v_dot = aba(q, v, u - F v)."""
    data = model.createData()

    def f(qs: np.ndarray, vs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return vs, pin.aba(model, data, qs, vs, u - F * vs)

    k1 = f(q, v)
    k2 = f(q + 0.5 * h * k1[0], v + 0.5 * h * k1[1])
    k3 = f(q + 0.5 * h * k2[0], v + 0.5 * h * k2[1])
    k4 = f(q + h * k3[0], v + h * k3[1])
    return (q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
            v + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]))


def load(path: str, name: str):  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def rk4_jacobian(model: pin.Model, q: np.ndarray, v: np.ndarray, u: np.ndarray,
                 F: np.ndarray, h: float) -> np.ndarray:
    """d (q, v)_{k+1} / d (q, v, u)_k of one RK4 step, by the chain rule through the stages."""
    data, nv = model.createData(), model.nv
    eye = np.eye(3 * nv)
    x0 = (q, v, eye[:nv], eye[nv:2 * nv])
    qs, vs, dqs, dvs = x0
    sum_q, sum_v = 0 * eye[:nv], 0 * eye[:nv]
    for c, w in ((0.5, 1.0), (0.5, 2.0), (1.0, 2.0), (None, 1.0)):
        a_q, a_v, Minv = pin.computeABADerivatives(model, data, qs, vs, u - F * vs)
        a = data.ddq.copy()
        dk_v = a_q @ dqs + (a_v - Minv * F) @ dvs + Minv @ eye[2 * nv:]
        sum_q, sum_v = sum_q + w * dvs, sum_v + w * dk_v
        if c is not None:
            qs, vs = q + c * h * vs, v + c * h * a
            dqs, dvs = x0[2] + c * h * dvs, x0[3] + c * h * dk_v
    return np.vstack([x0[2] + h / 6 * sum_q, x0[3] + h / 6 * sum_v])


def check_linearize(path: str) -> int:
    module = load(path, "_linearize")
    model = pin.buildSampleModelManipulator()
    nv, N, h = model.nv, 3, 1e-3
    rng = np.random.default_rng(0)
    q, v, u = (rng.uniform(-1, 1, (N, nv)) for _ in range(3))
    F = np.full(nv, 0.1)
    A, B = np.empty((N, 2 * nv, 2 * nv)), np.empty((N, 2 * nv, nv))
    module.step_jacobians_into(model, q, v, u, F, h, 1, 1, A, B)
    J = np.array([rk4_jacobian(model, q[k], v[k], u[k], F, h) for k in range(N)])
    err_jac = np.abs(np.concatenate([A, B], axis=2) - J).max()
    # Riccati on a small random problem against the dense least squares it solves
    nx, ny, Nr = 3, 2, 4
    A_, B_ = rng.normal(size=(Nr, nx, nx)), rng.normal(size=(Nr, nx, 1))
    C_ = rng.normal(size=(Nr + 1, ny, nx))
    e, uu, du = rng.normal(size=(Nr, ny)), np.zeros((Nr, 1)), np.empty((Nr, 1))
    Q, R, S = np.eye(ny), np.eye(1), np.zeros((1, 1))
    K, L = np.empty((Nr, 1, nx)), np.empty((Nr, 1, 1))
    module.riccati_gains_into(A_, B_, C_, Q, R, S, K, L)
    module.riccati_apply_into(A_, B_, C_, Q, S, K, L, e, uu, du)
    G = np.zeros((Nr * ny, Nr))
    for j in range(Nr):
        x = B_[j][:, 0]
        for k in range(j + 1, Nr + 1):
            G[(k - 1) * ny:k * ny, j] = C_[k] @ x
            if k < Nr:
                x = A_[k] @ x
    dense = np.linalg.solve(G.T @ G + np.eye(Nr), G.T @ e.ravel())
    err_ric = np.abs(du[:, 0] - dense).max()
    ok = err_jac < 1e-9 and err_ric < 1e-9
    print(f"jacobians {err_jac:.3e}, riccati {err_ric:.3e}: {'ok' if ok else 'MISMATCH'}")
    return 0 if ok else 1


def main(path: str, name: str = "rollout") -> int:
    if name == "linearize":
        return check_linearize(path)
    module = load(path, "_rollout")
    model = pin.buildSampleModelManipulator()
    nv = model.nv
    rng = np.random.default_rng(0)
    q0, v0 = rng.uniform(-1, 1, nv), rng.uniform(-1, 1, nv)
    N, h = 3, 1e-3
    c = rng.uniform(-5, 5, (N, nv))
    F = np.full(nv, 0.1)
    q, v = np.empty((N + 1, nv)), np.empty((N + 1, nv))
    u = np.zeros((N, nv))
    steps, diverged = module.rollout_into(model, q0, v0, c, np.zeros((nv, 2 * nv)), F, None,
                                          h, 1e3, 1, q, v, u)
    qk, vk = q0, v0
    for k in range(N):
        qk, vk = reference(model, qk, vk, c[k], F, h)
    error = max(np.abs(q[-1] - qk).max(), np.abs(v[-1] - vk).max())
    ok = steps == N and not diverged and error < 1e-9 and np.array_equal(u, c)
    print(f"steps={steps} diverged={diverged} error={error:.3e}: {'ok' if ok else 'MISMATCH'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
