"""The paper's two discrete-time learning laws (section 6) and their combination with an
operator:

    Law 1:  u_k^{i+1} = u_k^i + L_k^i (e_{k+1}^i - e_{k-1}^i) / 2     (eq. 10 form)
    Law 2:  u_k^{i+1} = u_k^i + L_k^i e_{k+1}^i
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from ilc_pin.trial import Trial
from ilc_pin.learning.base import Update
from ilc_pin.learning.operators import Operator


class Law(ABC):
    """Maps the trial's error e, shape (N+1, 2m), to the signal s_k the gain multiplies."""

    name: str

    @abstractmethod
    def signal(self, e: np.ndarray) -> np.ndarray:
        """s_k for k = 0..N-1, shape (N, 2m)."""


@dataclass(frozen=True)
class Law1(Law):
    """Central difference s_k = (e_{k+1} - e_{k-1}) / 2.

    At k = 0, e_{-1} does not exist (docs/paper-reading.md, reading 6): `boundary="one_sided"` (default)
    uses the forward difference e_1 - e_0, which has the same scale as the central one;
    `boundary="repeat"` sets e_{-1} := e_0, giving (e_1 - e_0) / 2.
    """

    boundary: str = "one_sided"
    name: str = "1"

    def signal(self, e: np.ndarray) -> np.ndarray:
        s = np.empty((len(e) - 1, e.shape[1]))
        s[1:] = 0.5 * (e[2:] - e[:-2])
        s[0] = (e[1] - e[0]) * (1.0 if self.boundary == "one_sided" else 0.5)
        return s


@dataclass(frozen=True)
class Law2(Law):
    """Output error s_k = e_{k+1}."""

    name: str = "2"

    def signal(self, e: np.ndarray) -> np.ndarray:
        return e[1:]


@dataclass(frozen=True)
class LawUpdate(Update):
    """A law with an operator: delta_k = L_k s_k for all k at once (batched)."""

    law: Law
    operator: Operator

    def delta(self, trial: Trial) -> np.ndarray:
        s = self.law.signal(trial.e)
        L = self.operator.gains(trial)
        return np.einsum("kij,kj->ki", L, s) if L.ndim == 3 else s @ L.T
