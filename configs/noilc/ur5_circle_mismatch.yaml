# UR5, joint-space circle (paper eq. 17) in shoulder_lift / elbow, gravity on, PD feedback,
# norm-optimal ILC; the plant's link inertias are 20 % above the learner's model and q,
# q_dot are measured with noise.
name: ur5_circle_mismatch
description: UR5 joint circle with gravity, plant inertias +20 %, measurement noise.
robot:
  source: ur5
  gravity: [0.0, 0.0, -9.81]
plant:
  robot:
    source: ur5
    gravity: [0.0, 0.0, -9.81]
    inertia:
      - {link: shoulder_link, scale: 1.2}
      - {link: upper_arm_link, scale: 1.2}
      - {link: forearm_link, scale: 1.2}
      - {link: wrist_1_link, scale: 1.2}
      - {link: wrist_2_link, scale: 1.2}
      - {link: wrist_3_link, scale: 1.2}
time: {dt: 0.002, T: 2.0}
reference:
  type: circle
  amplitude: 0.3
  omega: 6.283185307179586
  start: [0.0, -1.2, 1.5, -1.5, -1.57, 0.0]
  axes: [1, 2]
initial_state: {velocity: on_reference}
# Kp = w^2 M_ii(q0), Kv = 2 w M_ii(q0), w = 20 rad/s: critically damped joint by joint.
feedback:
  type: pd
  Kp: [690.0, 1090.0, 340.0, 97.0, 101.0, 6.9]
  Kv: [69.0, 109.0, 34.0, 9.7, 10.0, 0.69]
conditions:
  seed: 0
  noise: {q_std: 1.0e-4, v_std: 1.0e-3}
learning:
  updates:
    - law: norm_optimal
      Q: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01]
      R: 1.0e-7
stop: {tolerance: 1.0e-4, max_iterations: 50}
