# configs/robot/panda_torque_circle.yaml within the arm's limits: constrained norm-optimal
# ILC (learning/constrained.py). Each update is the norm-optimal update on the same
# linearized trial model, but no larger than the bounds below allow for the trial it
# predicts: the applied torque (the command without gravity, which the robot adds itself)
# per joint in N m, its rate (a Franka's FCI rejects torque rates above 1000 N m/s), the
# joint positions (URDF limits less 0.05 rad) and velocities (90 % of the URDF's).
#
# The effort bounds sit above what trial 0 (feedback only: 26.9 N m on joint 2, 15.5 N m
# on joint 4) and the learned motion (21.1 and 11.8 N m) need, so every trial of the run
# stays within them and J reaches 1e-6. benchmarks/constrained_study.py sets them below
# what the motion needs (docs/guide/learning-laws.md).
#
#   ilc-pin run configs/constrained/panda_torque_limited.yaml
name: panda_torque_limited
description: Panda joint circle on the torque channel, constrained norm-optimal ILC (effort, rate, position and velocity bounds).
robot:
  source: panda
time: {dt: 0.001, T: 2.0}
reference:
  type: circle
  amplitude: 0.3
  omega: 3.141592653589793
  axes: [1, 3]
  start: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
  at_rest: true
initial_state: {velocity: at_rest}
channel:
  type: torque
  robot_compensates: [gravity]
feedback:
  type: pd
  Kp: [400.0, 400.0, 400.0, 400.0, 40.0, 40.0, 10.0]
  Kv: [40.0, 40.0, 40.0, 40.0, 4.0, 4.0, 1.0]
learning:
  updates:
    - law: norm_optimal
      Q: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.001, 0.001, 0.001, 0.001, 0.001, 0.001, 0.001]
      R: 1.0e-7
      constraints:
        effort: [20.0, 28.0, 20.0, 17.0, 5.0, 5.0, 5.0]
        rate: 1000.0
        position_margin: 0.05
        velocity_factor: 0.9
stop: {tolerance: 1.0e-6, max_iterations: 30}
