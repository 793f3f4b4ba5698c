# Model mismatch: the simulated plant is the m = 10 kg arm, the learner uses the 2 kg model.
name: ex1b_law2b_mass_mismatch
description: Example 1B, law 2.b; the plant has the printed 10 kg links, the learner believes 2 kg.
robot:
  source: planar_2link        # m = 2 kg reading (see robots/README.md)
  gravity: [0.0, 0.0, 0.0]    # "No gravity was present."
plant:
  robot:
    source: planar_2link
    gravity: [0.0, 0.0, 0.0]
    inertia: [{link: link1, mass: 10.0}, {link: link2, mass: 10.0}]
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
