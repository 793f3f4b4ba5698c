"""Run by the build in a child process: load a freshly built module and check it against
pin.aba on Pinocchio's sample manipulator. Exit 0 if it agrees; any crash stays here.

    python selfcheck.py PATH_TO_MODULE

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


def main(path: str) -> int:
    spec = importlib.util.spec_from_file_location("_rollout", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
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
    sys.exit(main(sys.argv[1]))
