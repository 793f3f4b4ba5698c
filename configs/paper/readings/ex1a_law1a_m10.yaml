# Example 1A: weakly damped arm (URDF damping F = 1), no feedback, law 1.a.
name: ex1a_law1a_m10
description: Paper Example 1A, law 1 with the pseudoinverse operator a, no feedback.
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
feedback: {type: none}
learning:
  updates:
    - {law: 1, operator: a}
stop: {tolerance: 1.0e-4, max_iterations: 50}
paper: {example: "1A", row: "Law 1, Op. a (no feedback)", J_over_1e4: 0.13, iterations: 7,
        reading: "m = 10 kg (printed), start on the reference"}
