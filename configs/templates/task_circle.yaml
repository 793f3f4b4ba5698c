# Template: the tool frame draws a circle in task space, on any arm. Only `robot.source`
# is robot-specific: the tool frame is the registry's (else the tip of the moving chain),
# the tracked axes are those it can move along (x, y, z for a spatial arm), the start
# posture is the most manipulable of 64 seeded ones, and the circle, in the first two
# tracked axes, has radius 0.1 x the arm's reach (reference type robot_circle). The
# task-space PD gains and the norm-optimal weights come from the model (auto).
# Gravity on, 1 kHz, T = 2 s.
name: "{robot}_task_circle"   # {robot}: the robot's name, so each arm gets its own runs/ folder
description: Task-space circle of the tool frame placed on the robot, auto task PD, norm-optimal ILC.
robot:
  source: panda
time: {dt: 0.001, T: 2.0}
reference: {type: robot_circle, omega: 3.141592653589793, fraction: 0.05}
output: {type: task, frame: auto, axes: auto}
feedback: {type: task_pd, Kp: auto, Kv: auto, Kd: auto, Kn: auto}
learning:
  updates:
    - {law: norm_optimal, Q: auto, R: auto}
stop: {tolerance: 1.0e-6, max_iterations: 30}   # J in m^2: 1 mm RMS
