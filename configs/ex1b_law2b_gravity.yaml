# Paper Remark 2: "Including gravity does not essentially change the learning behaviour."
name: ex1b_law2b_gravity
description: Example 1B, law 2.b, with gravity in the plane of motion (paper Remark 2).
robot:
  source: planar_2link        # m = 2 kg reading (see robots/README.md)
  gravity: [0.0, -9.81, 0.0]   # in the x-y plane of motion, so it acts on the joints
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
stop: {tolerance: 1.0e-4, max_iterations: 50}
