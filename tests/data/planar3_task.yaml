# A short task-space run for the viewer's tests: paper Example 2A (planar 3-link arm, its end
# effector on a circle in x-y, kinematic plant, law 2.b), 3 trials.
name: planar3_task
description: planar_3link end effector on a task-space circle, law 2.b, stopped after 2 updates.
robot:
  source: planar_3link
  gravity: [0.0, 0.0, 0.0]
plant: {type: kinematic, damping: 10.0}
time: {dt: 0.02, T: 1.0}
reference: {type: circle, amplitude: 0.25, omega: 6.283185307179586}
initial_state:
  q0: [1.0471975511965976, -2.0943951023931953, 2.0943951023931953]
  velocity: on_reference
output: {type: task, frame: ee, axes: [x, y], jacobian: simplified}
learning:
  updates:
    - {law: 2, operator: b, Lp: 10.0, Lv: 10.0}
stop: {tolerance: 1.0e-8, max_iterations: 2}
