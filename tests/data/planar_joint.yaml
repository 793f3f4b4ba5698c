# A short planar 2-link joint-space run for the viewer's tests (primitive-shape URDF).
# Paper Example 1B setting (circle in joint space, PD + law 2 with operator b), 4 trials.
name: planar_joint
description: planar_2link, law 2 with the constant operator b, stopped after 3 updates.
robot:
  source: planar_2link
  gravity: [0.0, 0.0, 0.0]
time: {dt: 0.005, T: 0.5}
reference:
  type: circle
  amplitude: 0.5
  omega: 6.283185307179586
  start: [1.0, -1.0]
initial_state: {velocity: on_reference}
feedback: {type: pd, Kp: [10.0, 10.0], Kv: [50.0, 50.0]}
learning:
  updates:
    - law: 2
      operator: b
      L: [[500.0, 0.0, 50.0, 0.0], [0.0, 500.0, 0.0, 50.0]]
stop: {tolerance: 1.0e-8, max_iterations: 3}
