"""Animation time <-> (chosen iteration, trial sample).

The chosen iterations play one after the other: iteration i's trial time t in [0, T] is shown
at animation time `starts[i] + t / speed`, then the arm holds its final pose for `hold`
seconds before the next iteration starts. Frames are spaced 1 / fps in animation time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ilc_pin.viewer.scene import Replay


@dataclass(frozen=True)
class Timeline:
    """segment: (F,) position in `Replay.segments` shown at frame f; sample: (F,) trial sample
    index shown at frame f; starts: animation time [s] at which each segment starts."""

    fps: int
    speed: float
    segment: np.ndarray
    sample: np.ndarray
    starts: tuple[float, ...]

    @property
    def n_frames(self) -> int:
        return len(self.segment)

    @property
    def duration(self) -> float:
        """Animation length [s] (time of the last frame)."""
        return (self.n_frames - 1) / self.fps

    def time_of(self, segment: int, t: float) -> float:
        """Animation time [s] at which segment `segment` shows trial time t [s]."""
        return self.starts[segment] + t / self.speed


def build_timeline(replay: Replay, fps: int = 30, speed: float = 1.0,
                   hold: float = 0.5) -> Timeline:
    """Frames for every chosen iteration in turn; speed 0.5 plays at half real time."""
    if fps <= 0 or speed <= 0 or hold < 0:
        raise ValueError(f"need fps > 0, speed > 0, hold >= 0; got {fps}, {speed}, {hold}")
    seg: list[np.ndarray] = []
    sample: list[np.ndarray] = []
    starts = []
    n = 0
    for i, s in enumerate(replay.segments):
        starts.append(n / fps)
        n_play = int(np.ceil(s.T / speed * fps)) + 1
        t = np.minimum(np.arange(n_play) * speed / fps, s.T) + s.t[0]
        k = np.clip(np.searchsorted(s.t, t - 1e-9), 0, len(s.t) - 1)
        k = np.concatenate([k, np.full(int(round(hold * fps)), len(s.t) - 1)])
        seg.append(np.full(len(k), i))
        sample.append(k)
        n += len(k)
    return Timeline(fps, speed, np.concatenate(seg), np.concatenate(sample), tuple(starts))
