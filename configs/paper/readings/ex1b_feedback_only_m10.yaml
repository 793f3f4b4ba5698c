# Example 1B, Table 1 row "Feedback only": trial 0 with PD feedback and u_ff = 0.
name: ex1b_feedback_only_m10
description: Paper Example 1B, PD feedback only (no learning).
robot:
  source: planar_2link_m10    # m = 10 kg: the printed link mass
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
  updates: []
stop: {tolerance: 1.0e-4, max_iterations: 0}
paper: {example: "1B", row: "Feedback only", J_over_1e4: 198.0, iterations: null,
        reading: "m = 10 kg (printed), start on the reference"}
