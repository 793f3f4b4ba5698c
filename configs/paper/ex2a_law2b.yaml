# Example 2A: the planar 3-link arm's end effector learns a circle (17) of radius 0.25 m,
# three times in T = 3 s. Kinematic model (18) with velocity damping D = 10 (the damped
# case), u a joint acceleration; simplified output Jacobian G = [[J, 0], [0, J]]; law 2.b.
# The paper does not give L (docs/paper-reading.md, reading 7). A sweep over Lv in {5, 10, 20, 40} and
# Lp/Lv in {1, 5, 10} (docs/guide/paper.md) converges for Lv <= 10 with Lp = Lv and
# diverges for Lv >= 20; we use the fastest, L = [10 I, 10 I] acting on G^+ e.
name: ex2a_law2b
description: Paper Example 2A, damped kinematic 3-link arm, task-space circle, law 2.b.
robot:
  source: planar_3link
  gravity: [0.0, 0.0, 0.0]
plant: {type: kinematic, damping: 10.0}
time: {dt: 0.02, T: 3.0}
reference:
  type: circle              # r1(0) defaults to the end-effector position at q0
  amplitude: 0.25
  omega: 6.283185307179586
initial_state:
  q0: [1.0471975511965976, -2.0943951023931953, 2.0943951023931953]   # [pi/3, -2pi/3, 2pi/3]
  velocity: on_reference    # q_dot(0) = J^+ r2(0) (docs/paper-reading.md, readings 2 and 7)
output: {type: task, frame: ee, axes: [x, y], jacobian: simplified}
learning:
  updates:
    - {law: 2, operator: b, Lp: 10.0, Lv: 10.0}
stop: {tolerance: 1.0e-4, max_iterations: 50}
paper: {example: "2A", row: "Law 2, Op. b (damped, D = 10)", J_over_1e4: 0.55, iterations: 9,
        reading: "start on the reference"}
