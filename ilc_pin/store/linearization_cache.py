"""The frozen linearization of `linearize: prediction` kept in a session folder, so that
`ilc-pin step` (a new process per trial) does not recompute it at every step.

A file `DIR/cache/norm_optimal_<key>.npz` holds the linearization (A, B, C) and the
Riccati gains (K, L) of one norm-optimal update. The key is a SHA-256 over everything
they are computed from: the resolved config, the update's config path, the learner's
model (its whole `pin.Model`, so an edited URDF never matches), the initial feedforward,
the versions of ilc_pin, Pinocchio and numpy and the source of the code that computes
them. A changed config or model gives another key, so a stale file is never read; a
missing, damaged or inconsistent file is recomputed (logged), never an error.
"""

from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ilc_pin.safe_fs import links_below
from ilc_pin._version import __version__
from ilc_pin.learning.base import LearnerModel
from ilc_pin.learning.linearization import Linearization
from ilc_pin.learning.norm_optimal import RiccatiGains

log = logging.getLogger(__name__)

FOLDER = "cache"
_SOURCES = ("learning/linearization.py", "learning/norm_optimal.py", "learning/prediction.py",
            "sim/fast/linearize.cpp", "sim/plant.py", "sim/rollout.py", "trial.py",
            "sim/feedback.py", "model/outputs.py")
_ROOT = Path(__file__).resolve().parents[1]  # the ilc_pin package


def cache_key(resolved_config: dict[str, Any], path: str, learner: LearnerModel,
              u_ff0: np.ndarray) -> str:
    """SHA-256 (hex) of what the frozen linearization of update `path` depends on."""
    h = hashlib.sha256()
    h.update(json.dumps(resolved_config, sort_keys=True, default=str).encode())
    h.update(path.encode())
    model = learner.robot.model.saveToString() if learner.robot is not None else "kinematic"
    h.update(model.encode())
    h.update(np.ascontiguousarray(u_ff0, float).tobytes())
    h.update(f"{__version__} {pin.__version__} {np.__version__}".encode())
    for rel in _SOURCES:
        source = _ROOT / rel
        h.update(source.read_bytes() if source.is_file() else f"no {rel}".encode())
    return h.hexdigest()


def file_name(key: str) -> str:
    """The file of `key`, relative to the session folder."""
    return f"{FOLDER}/norm_optimal_{key[:32]}.npz"


class LinearizationCache:
    """The frozen linearizations of a session folder: `get` reads one (None when absent or
    unusable), `put` remembers one to write; `pending` holds the files (relative path ->
    npz bytes) the next committed step writes."""

    def __init__(self, directory: Path) -> None:
        self.dir = Path(directory)
        self.pending: dict[str, bytes] = {}

    def get(self, key: str) -> tuple[Linearization, RiccatiGains | None] | None:
        import zipfile  # here: a run without a session never needs it (start-up time)

        path = self.dir / file_name(key)
        if links_below(self.dir, path) is not None:  # never read through a link in a session
            log.warning("the cached linearization %s is reached through a symbolic link; "
                        "not reading it", path)
            return None
        if not path.is_file():
            return None
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: np.array(z[k]) for k in z.files}
            return _check(arrays, key)
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
            log.warning("the cached linearization %s is unusable (%s); recomputing it", path,
                        exc)
            return None

    def put(self, key: str, lin: Linearization, gains: RiccatiGains | None) -> None:
        arrays: dict[str, Any] = {"key": np.str_(key), "A": lin.A, "B": lin.B, "C": lin.C}
        if gains is not None:
            arrays |= {"K": gains.K, "L": gains.L}
        import io

        buf = io.BytesIO()
        np.savez(buf, **arrays)
        self.pending[file_name(key)] = buf.getvalue()


def _check(z: dict[str, np.ndarray], key: str) -> tuple[Linearization, RiccatiGains | None]:
    """The stored arrays as (Linearization, gains); ValueError if they do not fit together."""
    if str(z["key"]) != key:
        raise ValueError("written for another key")
    A, B, C = z["A"], z["B"], z["C"]
    if A.ndim != 3 or B.ndim != 3 or C.ndim != 3:
        raise ValueError("arrays of the wrong rank")
    N, nx, nv = B.shape
    if A.shape != (N, nx, nx) or C.shape[0] != N + 1 or C.shape[2] != nx:
        raise ValueError(f"inconsistent shapes A {A.shape}, B {B.shape}, C {C.shape}")
    gains = None
    if "K" in z:
        gains = RiccatiGains(z["K"], z["L"])
        if gains.K.shape != (N, nv, nx) or gains.L.shape != (N, nv, nv):
            raise ValueError(f"inconsistent gains K {gains.K.shape}, L {gains.L.shape}")
    if not all(np.isfinite(a).all() for a in z.values() if a.dtype.kind == "f"):
        raise ValueError("not finite")
    return Linearization(A, B, C), gains
