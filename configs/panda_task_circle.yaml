# Panda's hand TCP draws a horizontal circle of radius 0.1 m (x, y, z tracked) with the
# torque-driven plant, gravity and task-space PD feedback. 7 joints for 3 task coordinates:
# the gradient-projection term (paper eq. 16) uses the 4-D null space to climb
# w = manipulability + joint-limit distance, keeping the arm away from singular
# configurations and from its joint limits while it learns to track.
# Law 2 with operator b, L G^+ e, L = (beta/dT) [ratio M(q0), M(q0)], beta = 0.1,
# ratio = 0.5 1/s. The joint damping Kd matters: with Kd ten times smaller the null-space
# motion grows over the iterations until the run stops "singular".
name: panda_task_circle
description: Panda end effector learns a 3-D circle in task space using its redundancy (gravity, task PD, law 2.b + gradient projection).
robot: {source: panda}
time: {dt: 0.002, T: 2.0}
reference: {type: circle, amplitude: 0.1, omega: 3.141592653589793, axes: [0, 1]}
initial_state:
  q0: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
  velocity: on_reference
output: {type: task, frame: panda_hand_tcp, axes: [x, y, z], jacobian: full}
feedback:
  type: task_pd
  Kp: 1000.0                                  # N/m
  Kv: 100.0                                   # N s/m
  Kd: [20.0, 20.0, 20.0, 20.0, 2.0, 2.0, 0.5]  # N m s/rad, joint damping
  Kn: [50.0, 50.0, 50.0, 50.0, 5.0, 5.0, 1.0]  # N m/rad, posture stiffness in the null space
learning:
  updates:
    - {law: 2, operator: b, inertia_scaled: {beta: 0.1, ratio: 0.5}}
  phases:
    - {name: tracking}
    - name: optimise
      iterations: 10
      redundancy: {alpha: 20.0, criteria: {manipulability: 1.0, joint_limits: 10.0}}
    - {name: retrack}
stop: {tolerance: 1.0e-6, max_iterations: 100}   # J in m^2: 1 mm RMS
