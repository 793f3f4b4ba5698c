# Example 1B, Table 1 row "Law 2, Op. a": the Newton method diverges.
name: ex1b_law2a_m10
description: Paper Example 1B, law 2 with the pseudoinverse operator a (diverges).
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
    - {law: 2, operator: a}
stop: {tolerance: 1.0e-4, max_iterations: 50}
paper: {example: "1B", row: "Law 2, Op. a", J_over_1e4: null, iterations: null,
        reading: "m = 10 kg (printed), start on the reference"}
