# Norm-optimal ILC on the Example 1B plant with model errors: the plant's link inertias are
# 20 % above the learner's model and q, q_dot are measured with Gaussian noise. Everything
# else is Example 1B (ex1b_noilc.yaml).
name: ex1b_noilc_mismatch
description: Example 1B, norm-optimal ILC, plant inertias +20 % and measurement noise.
robot:
  source: planar_2link        # the learner's model: m = 2 kg reading
  gravity: [0.0, 0.0, 0.0]
plant:
  robot:
    source: planar_2link
    gravity: [0.0, 0.0, 0.0]
    inertia: [{link: link1, scale: 1.2}, {link: link2, scale: 1.2}]
time: {dt: 0.005, T: 0.5}
reference:
  type: circle
  amplitude: 0.5
  omega: 6.283185307179586
  start: [1.0, -1.0]
initial_state: {velocity: on_reference}
feedback: {type: pd, Kp: [10.0, 10.0], Kv: [50.0, 50.0]}
conditions:
  seed: 0
  noise: {q_std: 1.0e-4, v_std: 1.0e-3}   # [rad], [rad/s]
learning:
  updates:
    - {law: norm_optimal, Q: [1.0, 1.0, 0.01, 0.01], R: 1.0e-7}
stop: {tolerance: 1.0e-4, max_iterations: 50}
