# Norm-optimal ILC on the plant of the paper's Example 1B, exact model (plant = learner).
name: ex1b_noilc
description: Example 1B plant and PD feedback, norm-optimal ILC, exact model.
robot:
  source: planar_2link        # m = 2 kg reading (see robots/README.md)
  gravity: [0.0, 0.0, 0.0]    # "No gravity was present."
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
    # Q weighs e = [e1 (rad); e2 (rad/s)] at every sample; R the change of u_ff (N m).
    - {law: norm_optimal, Q: [1.0, 1.0, 0.01, 0.01], R: 1.0e-7}
stop: {tolerance: 1.0e-4, max_iterations: 50}
