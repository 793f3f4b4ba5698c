# Example 1B, Table 1 row "1.a & 2.b": both updates applied each iteration.
name: ex1b_law1a_law2b_m10
description: Paper Example 1B, laws 1.a and 2.b summed.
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
  updates:
    - {law: 1, operator: a}
    - law: 2
      operator: b
      L: [[500.0, 0.0, 50.0, 0.0], [0.0, 500.0, 0.0, 50.0]]
stop: {tolerance: 1.0e-4, max_iterations: 50}
paper: {example: "1B", row: "1.a & 2.b", J_over_1e4: 0.7, iterations: 5,
        reading: "m = 10 kg (printed), start on the reference"}
