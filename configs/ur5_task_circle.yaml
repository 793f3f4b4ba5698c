# UR5's tool0 draws a horizontal circle of radius 0.1 m in task space (x, y, z), with the
# torque-driven plant, gravity and task-space PD feedback. Position-only tracking with six
# joints would leave a 3-D null space to drift in; locking the three wrist joints (at 0)
# makes the arm non-redundant: three joints for three task coordinates.
# Law 2 with operator b, L G^+ e, its constant L derived once from the learner's model:
# L = (beta/dT) [ratio M(q0), M(q0)] with beta = 0.05, ratio = 0.5 1/s (beta = 0.1 or a
# diagonal-only M drives the arm into a singular configuration).
name: ur5_task_circle
description: UR5 (wrist locked) end effector learns a 3-D circle in task space, gravity, task PD, law 2.b.
robot:
  source: ur5
  locked_joints: [wrist_1_joint, wrist_2_joint, wrist_3_joint]
time: {dt: 0.002, T: 2.0}
reference: {type: circle, amplitude: 0.1, omega: 3.141592653589793, axes: [0, 1]}
initial_state:
  q0: [0.0, -1.571, 1.571]
  velocity: on_reference
output: {type: task, frame: tool0, axes: [x, y, z], jacobian: full}
feedback: {type: task_pd, Kp: 1000.0, Kv: 100.0, Kd: 5.0}
learning:
  updates:
    - {law: 2, operator: b, inertia_scaled: {beta: 0.05, ratio: 0.5}}
stop: {tolerance: 1.0e-6, max_iterations: 50}   # J in m^2: 1 mm RMS
