# A Franka FR3 in joint impedance with feedforward, driven through libfranka (plant.type:
# franka, optional extra ilc_pin[franka]). Each trial: move to q0 at 20 % of the joint
# limits, wait at rest, then a 1 kHz callback indexed by the robot's time sends
#   tau = tau_ff + K (q_ref - q) + D (v_ref - q_dot) + c(q, q_dot)
# without gravity (the arm adds it), with c the Coriolis torque of the robot's own model
# (libfranka's load_model). The learner learns tau_ff; its closed-loop model is the
# impedance itself: feedback Kp, Kv must equal plant.franka.stiffness, damping (checked).
# K is that of Franka's joint impedance example; D is too, on joints 1-4, but lower on the
# wrist (15, 15, 3 instead of 30, 25, 15): the learner's Panda model has no motor
# armature, and with joint 7's link inertia alone (0.0067 kg m^2) a damping of 15 N m s/rad
# held over 1 ms (D dT / M = 2.2 > 2) makes its model of the 1 kHz loop unstable.
#
# The learner's model is example-robot-data's Panda (FER), not the FR3 (see
# configs/robot/fr3_torque_circle.yaml and benchmarks/franka_model_mismatch.py).
#
# Against the simulator (docs/guide/franka.md):
#   scripts/franky_sim_ns.sh ilc-pin run configs/robot/fr3_impedance_circle.yaml \
#       --set plant.franka.host=127.0.0.1 --set plant.franka.realtime=ignore
name: fr3_impedance_circle
description: FR3 joint circle in joint impedance with learned feedforward torque through libfranka, norm-optimal ILC on a Panda model.
robot:
  source: panda
plant:
  type: franka
  franka:
    host: 172.16.0.2          # the arm's FCI address (127.0.0.1 for franky-sim)
    realtime: enforce         # ignore for a simulator or a kernel without PREEMPT_RT
    interface: joint_impedance
    stiffness: [600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0]
    damping: [50.0, 50.0, 50.0, 50.0, 15.0, 15.0, 3.0]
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
  Kp: [600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0]
  Kv: [50.0, 50.0, 50.0, 50.0, 15.0, 15.0, 3.0]
learning:
  updates:
    - law: norm_optimal
      Q: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.001, 0.001, 0.001, 0.001, 0.001, 0.001, 0.001]
      R: 1.0e-7
measurement:
  start: command_stamps       # the log's t = 0 is the trial's first robot state
  estimate_delay: false       # robot time stamps: no delay to find
stop: {tolerance: 1.0e-6, max_iterations: 10}
