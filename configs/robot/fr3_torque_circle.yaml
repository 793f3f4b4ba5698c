# A Franka FR3 on its torque interface, driven through libfranka (plant.type: franka,
# optional extra ilc_pin[franka]). Each trial: move to q0 at 20 % of the joint limits,
# wait at rest, then a 1 kHz callback indexed by the robot's time sends
#   tau = command + Kp (q_ref - q) + Kv (v_ref - q_dot)
# without gravity (the arm adds it: channel.robot_compensates: [gravity]) and records every
# robot state. The circle (paper eq. 17) in joints 2 and 4 starts and ends at rest.
#
# The learner's model is example-robot-data's Panda (FER), not the FR3: no package this
# project depends on at run time ships an FR3 URDF (franky-sim, a test dependency, has the
# simulator's own). benchmarks/franka_model_mismatch.py measures how far apart they are.
#
# Against the simulator (docs/guide/franka.md):
#   scripts/franky_sim_ns.sh ilc-pin run configs/robot/fr3_torque_circle.yaml \
#       --set plant.franka.host=127.0.0.1 --set plant.franka.realtime=ignore
name: fr3_torque_circle
description: FR3 joint circle on the torque interface through libfranka, norm-optimal ILC on a Panda model.
robot:
  source: panda
plant:
  type: franka
  franka:
    host: 172.16.0.2          # the arm's FCI address (127.0.0.1 for franky-sim)
    realtime: enforce         # ignore for a simulator or a kernel without PREEMPT_RT
    interface: torque
    speed_factor: 0.2
    start_tolerance: 0.001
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
measurement:
  start: command_stamps       # the log's t = 0 is the trial's first robot state
  estimate_delay: false       # robot time stamps: no delay to find
stop: {tolerance: 1.0e-6, max_iterations: 10}
