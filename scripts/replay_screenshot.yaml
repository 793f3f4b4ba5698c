# The run shown in docs/replay.png (made by scripts/replay_screenshot.py): a UR5 following
# a cosine joint motion with weak PD feedback, so the first trial lags well behind its
# reference, and law 1 with the pseudoinverse operator learns it away (J 0.27 -> 8e-5 in 12
# updates). No gravity, as in the paper's Example 1.
name: ur5_replay
description: UR5 joint-space cosine motion, weak PD feedback plus law 1 with operator a.
robot:
  source: ur5
  gravity: [0.0, 0.0, 0.0]
time: {dt: 0.01, T: 1.0}
reference:
  type: cosine
  amplitude: [0.6, -0.4, 0.5, 0.3, 0.4, 0.3]
  omega: 6.283185307179586
  start: [-0.4, -1.3, 1.5, -1.3, -1.57, 0.0]
initial_state: {velocity: on_reference}
feedback: {type: pd, Kp: 10.0, Kv: 1.0}
learning:
  updates:
    - {law: 1, operator: a}
stop: {tolerance: 1.0e-5, max_iterations: 12}
