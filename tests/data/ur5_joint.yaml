# A short UR5 joint-space run for the viewer's tests (meshes from example-robot-data).
name: ur5_joint
description: UR5, cosine joint motion, PD feedback plus law 2 with the constant operator b.
robot:
  source: ur5
time: {dt: 0.01, T: 0.5}
reference:
  type: cosine
  amplitude: [0.8, -0.6, 0.9, 0.5, 0.6, 0.4]
  omega: 6.283185307179586
  start: [0.0, -1.2, 1.4, -1.2, -1.57, 0.0]
initial_state: {velocity: on_reference}
feedback: {type: pd, Kp: 40.0, Kv: 3.0}
learning:
  updates:
    - {law: 2, operator: b, Lp: 40.0, Lv: 3.0}
stop: {tolerance: 1.0e-8, max_iterations: 1}   # trials 0 and 1
