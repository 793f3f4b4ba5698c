# configs/robot/ur5_position_circle.yaml played on a robot the learner does not know: the
# UR5's URDF simulated by MuJoCo (plant.type: mujoco, optional extra ilc_pin[mujoco]),
# an independent engine with its own integrator (RK4 at 1 kHz) and joint model. The
# learner keeps its Pinocchio model and its servo model (channel.servo); the MuJoCo robot
# differs from it in:
#   - its joint servo: gains 20 % below the learner's model (plant.servo = 0.8 x channel.servo),
#   - joint armature 0.1 kg m^2 (rotor inertia the URDF does not have),
#   - Coulomb friction 0.5 N m per joint (MuJoCo frictionloss).
# The servo adds g(q) from MuJoCo's own model (gravity_compensation) at every 1 ms step.
#
#   ilc-pin run configs/robot/ur5_mujoco_position.yaml
#
# benchmarks/mujoco_study.py learns it with norm-optimal ILC and with law 2.b
# (docs/guide/mujoco.md, "Two MuJoCo robots and a study").
name: ur5_mujoco_position
description: UR5 on the position channel, played in MuJoCo (servo gains -20 %, armature, friction), norm-optimal ILC.
robot:
  source: ur5
plant:
  type: mujoco
  servo:
    type: pd
    Kp: [1360.0, 3360.0, 1120.0, 320.0, 320.0, 24.0]
    Kv: [48.0, 120.0, 40.0, 11.2, 11.2, 0.8]
    gravity_compensation: true
  mujoco:
    timestep: 0.001
    integrator: rk4
    armature: 0.1
    frictionloss: 0.5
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
safety:
  max_delta: 0.05
stop: {tolerance: 1.0e-6, max_iterations: 30}
