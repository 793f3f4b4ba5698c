# The UR5 of configs/robot/ur5_mujoco_position.yaml as a robot outside the learner: every
# trial of `ilc-pin run` is played by the stand-in robot program examples/mujoco_robot.py
# (MuJoCo at 1 kHz, servo gains 20 % below the learner's model, armature 0.1 kg m^2,
# friction loss 0.5 N m, encoder noise 1e-4 rad), which reads the command file and writes
# a 1 kHz /joint_states log with jittered stamps and a 0.3 s lead-in, as a robot's logger
# would. The same folder works with `ilc-pin step` by hand (docs/guide/mujoco.md).
#
#   ilc-pin run configs/robot/ur5_mujoco_external.yaml --out sessions/ur5
#
# The log's encoder noise would be learned as if it were tracking error (norm-optimal ILC
# with this small R inverts the servo up to high frequencies, and the safety gate then
# refuses the update): the log is low-passed at 20 Hz, zero-phase, before learning
# (measurement.lowpass_hz).
name: ur5_mujoco_external
description: UR5 on the position channel, each trial played by examples/mujoco_robot.py (MuJoCo), norm-optimal ILC.
robot:
  source: ur5
plant:
  type: external
  external:
    cwd: ../..                       # the program's folder: the repository root
    program: [python, examples/mujoco_robot.py, --robot, ur5, --gravity-compensation,
              --gain-scale, "0.8", --armature, "0.1", --frictionloss, "0.5", --noise, "1e-4"]
    measured_format: csv
    timeout: 120
time: {dt: 0.001, T: 2.0}
reference:
  type: circle
  amplitude: 0.3
  omega: 3.141592653589793
  axes: [1, 2]
  start: [0.0, -1.571, 1.571, -1.571, -1.571, 0.0]
  at_rest: true
initial_state: {velocity: at_rest}
channel:
  type: position
  servo:
    type: pd
    Kp: [1700.0, 4200.0, 1400.0, 400.0, 400.0, 30.0]
    Kv: [60.0, 150.0, 50.0, 14.0, 14.0, 1.0]
    gravity_compensation: true
learning:
  updates:
    - law: norm_optimal
      Q: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.001, 0.001, 0.001, 0.001, 0.001, 0.001]
      R: 1.0e-6
measurement:
  lowpass_hz: 20.0
safety:
  max_delta: 0.05
stop: {tolerance: 1.0e-6, max_iterations: 10}
