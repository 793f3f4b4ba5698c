# Franka Panda, joint-space circle (paper eq. 17) in joints 2 and 4, gravity on, PD
# feedback, norm-optimal ILC; the plant's link inertias are 20 % above the learner's model
# and q, q_dot are measured with noise. N = 2000 samples (dt = 1 ms, T = 2 s).
name: panda_circle_mismatch
description: Panda joint circle with gravity, plant inertias +20 %, measurement noise.
robot:
  source: panda
  gravity: [0.0, 0.0, -9.81]
plant:
  robot:
    source: panda
    gravity: [0.0, 0.0, -9.81]
    inertia:
      - {link: panda_link1, scale: 1.2}
      - {link: panda_link2, scale: 1.2}
      - {link: panda_link3, scale: 1.2}
      - {link: panda_link4, scale: 1.2}
      - {link: panda_link5, scale: 1.2}
      - {link: panda_link6, scale: 1.2}
      - {link: panda_link7, scale: 1.2}
      - {link: panda_hand, scale: 1.2}
      - {link: panda_leftfinger, scale: 1.2}
      - {link: panda_rightfinger, scale: 1.2}
time: {dt: 0.001, T: 2.0}
reference:
  type: circle
  amplitude: 0.3
  omega: 6.283185307179586
  start: [0.0, -0.8, 0.0, -2.2, 0.0, 2.0, 0.8]
  axes: [1, 3]
initial_state: {velocity: on_reference}
# Kp = w^2 M_ii(q0), Kv = 2 w M_ii(q0), w = 20 rad/s: critically damped joint by joint.
# The circle keeps joint 2 in [-1.1, -0.5] rad: near joint 2 = 0 the axes of joints 1 and 3
# align, M(q) has a tiny eigenvalue and this diagonal PD at dt = 1 ms turns unstable.
feedback:
  type: pd
  Kp: [209.0, 756.0, 497.0, 406.0, 12.7, 21.7, 2.7]
  Kv: [20.9, 75.6, 49.7, 40.6, 1.27, 2.17, 0.27]
conditions:
  seed: 0
  noise: {q_std: 1.0e-4, v_std: 1.0e-3}
learning:
  updates:
    - law: norm_optimal
      Q: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01]
      R: 1.0e-7
stop: {tolerance: 1.0e-4, max_iterations: 50}
