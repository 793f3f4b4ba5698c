# Panda (example-robot-data, fingers locked) tracks a circle in joints 2 and 4 at 1 kHz,
# with gravity, PD feedback and law 2.b. The constant gains L = [Lp, Lv] are scaled per joint
# by the diagonal of M(q0): Lv_j = 0.05 M_jj / dT, Lp_j = 4 Lv_j [1/s] (a small sweep:
# 0.1 or 0.2 instead of 0.05 diverges), so one gain pattern fits links whose inertias
# differ 200-fold. Tolerance 1e-6 rad^2 (1 mrad RMS), tighter than the paper's 1e-4.
name: panda_joint_circle
description: Panda joint-space circle (paper eq. 17 on joints 2 and 4), gravity, PD, law 2.b.
robot:
  source: panda
time: {dt: 0.001, T: 2.0}
reference:
  type: circle
  amplitude: 0.3
  omega: 3.141592653589793
  axes: [1, 3]
  start: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
initial_state: {velocity: on_reference}
feedback:
  type: pd
  Kp: [400.0, 400.0, 400.0, 400.0, 40.0, 40.0, 10.0]
  Kv: [40.0, 40.0, 40.0, 40.0, 4.0, 4.0, 1.0]
learning:
  updates:
    - law: 2
      operator: b
      Lp: [106.04, 310.77, 196.93, 191.23, 8.68, 10.85, 1.34]
      Lv: [26.51, 77.69, 49.23, 47.81, 2.17, 2.71, 0.33]
stop: {tolerance: 1.0e-6, max_iterations: 50}
