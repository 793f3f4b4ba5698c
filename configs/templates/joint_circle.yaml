# Template: a joint-space circle on any arm. Only `robot.source` is robot-specific: the
# circle runs in the two joints that carry the most inertia, centred in their ranges, of
# radius 0.1 x the smaller range (reference type robot_circle); the PD gains and the
# norm-optimal weights come from the model (auto). Gravity on, 1 kHz, T = 2 s.
# Copy it and set robot.source (see `ilc-pin robots`), e.g. `source: xarm7`.
name: "{robot}_joint_circle"   # {robot}: the robot's name, so each arm gets its own runs/ folder
description: Joint-space circle placed on the robot, auto PD gains, norm-optimal ILC.
robot:
  source: panda
time: {dt: 0.001, T: 2.0}
reference: {type: robot_circle, omega: 3.141592653589793, fraction: 0.1}
output: {type: joint}
feedback: {type: pd, Kp: auto, Kv: auto}
learning:
  updates:
    - {law: norm_optimal, Q: auto, R: auto}
stop: {tolerance: 1.0e-6, max_iterations: 30}   # J in rad^2: 1 mrad RMS
