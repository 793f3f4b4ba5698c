"""The Q-filter: zero-phase low-pass filtering of the updated feedforward,

    u_ff^{i+1} = Q(u_ff^i + sum_j delta_j(trial i))

Q is a Butterworth low-pass of the given order run forward and backward
(`ilc_pin.io.signals.Butterworth`, as scipy's `sosfiltfilt`): no phase lag, magnitude
|H(f)|^2 (so -6 dB at the cut-off), odd extension at both ends so a constant or a ramp passes unchanged. It works with every
learning law, since it acts on the summed result.
"""

from __future__ import annotations

import numpy as np

from ilc_pin.io.signals import Butterworth


class QFilter:
    """cutoff_hz: cut-off frequency [Hz], below the Nyquist frequency 1 / (2 dt);
    order: Butterworth order (the forward-backward filter has twice its roll-off)."""

    def __init__(self, cutoff_hz: float, order: int, dt: float) -> None:
        nyquist = 0.5 / dt
        if not 0.0 < cutoff_hz < nyquist:
            raise ValueError(f"cut-off {cutoff_hz} Hz must lie in (0, {nyquist:g}) Hz, "
                             f"the Nyquist frequency for dt = {dt} s")
        self.cutoff_hz, self.order, self.dt = cutoff_hz, order, dt
        self.butterworth = Butterworth(order, cutoff_hz, 1.0 / dt)

    @property
    def min_samples(self) -> int:
        """Shortest signal the forward-backward filter can pad (scipy's default padlen)."""
        return 3 * (2 * self.butterworth.sections + 1) + 1

    def __call__(self, u: np.ndarray) -> np.ndarray:
        """Filter along time (axis 0); u shape (N, ...) -> same shape."""
        return self.butterworth.filtfilt(u)
