# configs/robot/panda_torque_circle.yaml played on a robot the learner does not know: the
# Panda's URDF (fingers fixed) simulated by MuJoCo (plant.type: mujoco, optional extra
# ilc_pin[mujoco]), with its own integrator (RK4 at 1 kHz) and joint model. As on a
# Franka, the command is the torque without gravity: the robot adds g(q) itself, here from
# MuJoCo's own model (channel.robot_compensates: [gravity]), and its joint PD (feedback)
# runs in the same 1 ms loop. What the learner's Pinocchio model lacks: joint friction,
# Coulomb (frictionloss 0.6 N m on joints 1-4, 0.3 N m on 5-7) and viscous (damping
# 0.1 N m s/rad instead of the URDF's 0.003), and joint armature (0.02 / 0.01 kg m^2).
#
#   ilc-pin run configs/robot/panda_mujoco_torque.yaml
#
# benchmarks/mujoco_study.py learns it with norm-optimal ILC and with law 2.b
# (docs/guide/mujoco.md, "Two MuJoCo robots and a study").
name: panda_mujoco_torque
description: Panda on the torque channel (gravity by the robot), played in MuJoCo with joint friction, norm-optimal ILC.
robot:
  source: panda
plant:
  type: mujoco
  mujoco:
    timestep: 0.001
    integrator: rk4
    frictionloss: [0.6, 0.6, 0.6, 0.6, 0.3, 0.3, 0.3]
    damping: 0.1
    armature: [0.02, 0.02, 0.02, 0.02, 0.01, 0.01, 0.01]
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
saturation: {limit: urdf}
stop: {tolerance: 1.0e-6, max_iterations: 30}
