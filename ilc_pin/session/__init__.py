"""Trials played on a robot: measured trials, the safety gate, external and real robots.

- `sources`: measured logs -> `Trial` records (`MeasuredTrials`, `LogSource`), the same
  path for `step` sessions and robot plants;
- `session`: `Session`, the learning session of `ilc-pin step` (one folder, a command per
  trial); `safety`: the gate every command passes before it reaches a robot;
- `external`: an external robot program or object as the plant of `ilc-pin run`;
- `franka`: a Franka arm through libfranka as the plant of `ilc-pin run`.
"""
