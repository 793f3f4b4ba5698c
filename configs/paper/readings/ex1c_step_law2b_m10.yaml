# Example 1C: non-realizable ramp reference with a velocity step at t_s = 0.2 s, inputs
# saturated at |u_i| <= U = 200, law 2.b (law 1 cannot be used: infinite acceleration).
name: ex1c_step_law2b_m10
description: Paper Example 1C, step in the reference velocity, law 2.b with saturation.
robot:
  source: planar_2link_m10
  gravity: [0.0, 0.0, 0.0]
time: {dt: 0.005, T: 0.5}
reference:
  type: ramp_step
  start: [1.0, -1.0]
  v_before: [-1.0, 1.0]
  v_after: [2.0, -2.0]
  t_step: 0.2
initial_state: {velocity: on_reference}
feedback: {type: pd, Kp: [10.0, 10.0], Kv: [50.0, 50.0]}
saturation: {limit: 200.0}
learning:
  updates:
    - law: 2
      operator: b
      L: [[500.0, 0.0, 50.0, 0.0], [0.0, 500.0, 0.0, 50.0]]
# The reference is not realizable, so J cannot reach 1e-4: the paper stops when there is
# "no further improvement"; we stop after 10 trials without a new best J.
stop: {tolerance: 1.0e-4, max_iterations: 50, patience: 10}
paper: {example: "1C", row: "Step reference, Law 2, Op. b", J_over_1e4: null, iterations: 27,
        reading: "m = 10 kg (printed), start on the reference"}
