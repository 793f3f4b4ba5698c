# UR5 (example-robot-data) tracks a circle in joints 2 and 3 (shoulder lift, elbow) at 1 kHz,
# with gravity, PD feedback and law 2.b. The constant gains L = [Lp, Lv] are scaled per joint
# by the diagonal of M(q0): Lv_j = 0.05 M_jj / dT, Lp_j = 4 Lv_j [1/s] (a small sweep:
# 0.1 or 0.2 instead of 0.05 diverges), so one gain pattern fits links whose inertias
# differ 150-fold. UR5 has no joint friction: the strong velocity feedback (Kv) damps the
# arm, which the paper (section 5.3) notes is what keeps learning stable; with Kv = Kp / 10
# the same gains diverge. Tolerance 1e-6 rad^2 (1 mrad RMS), tighter than the paper's 1e-4.
name: ur5_joint_circle
description: UR5 joint-space circle (paper eq. 17 on joints 2 and 3), gravity, PD, law 2.b.
robot:
  source: ur5
time: {dt: 0.001, T: 2.0}
reference:
  type: circle
  amplitude: 0.3
  omega: 3.141592653589793
  axes: [1, 2]
  start: [0.0, -1.571, 1.571, -1.571, -1.571, 0.0]
initial_state: {velocity: on_reference}
feedback:
  type: pd
  Kp: [400.0, 400.0, 400.0, 40.0, 40.0, 10.0]
  Kv: [150.0, 150.0, 150.0, 15.0, 15.0, 3.0]
learning:
  updates:
    - law: 2
      operator: b
      Lp: [208.96, 524.12, 170.15, 48.23, 50.65, 3.43]
      Lv: [52.24, 131.03, 42.54, 12.06, 12.66, 0.86]
stop: {tolerance: 1.0e-6, max_iterations: 50}
