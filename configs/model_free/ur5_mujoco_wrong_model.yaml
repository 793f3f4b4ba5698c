# configs/robot/ur5_mujoco_position.yaml learned without a model: model-free gradient ILC
# (learning/model_free.py). The learner's model is badly wrong (every link's mass and
# rotational inertia at half the URDF's: robot.inertia below), the MuJoCo robot is the
# true URDF (plant.robot) with its own servo gains (20 % below the learner's servo model),
# joint armature 0.1 kg m^2 and Coulomb friction 0.5 N m. Model-free ILC never uses the
# model: after each learning trial the robot plays one probe trial, the trial's joint
# offsets plus the time-reversed position error (probe_scale 1 rad/rad on the position
# channel), and the time-reversed difference of the two responses is the gradient of J.
#
#   ilc-pin run configs/model_free/ur5_mujoco_wrong_model.yaml
#
# J < 1e-6 after 1 update (3 trials: 2 learning trials and 1 probe). benchmarks/
# model_free_study.py compares it with norm-optimal ILC and law 2.b on this wrong model
# (docs/guide/learning-laws.md, "Model-free gradient ILC").
name: ur5_mujoco_wrong_model
description: UR5 on the position channel in MuJoCo, learner's inertias at 0.5 x the URDF's, model-free gradient ILC.
robot:
  source: ur5
  inertia:
    - {link: base_link, scale: 0.5}
    - {link: shoulder_link, scale: 0.5}
    - {link: upper_arm_link, scale: 0.5}
    - {link: forearm_link, scale: 0.5}
    - {link: wrist_1_link, scale: 0.5}
    - {link: wrist_2_link, scale: 0.5}
    - {link: wrist_3_link, scale: 0.5}
plant:
  type: mujoco
  robot:
    source: ur5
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
    - law: model_free_gradient
      step: 1.0
      probe_scale: auto
safety:
  max_delta: 0.05
stop: {tolerance: 1.0e-6, max_iterations: 30}
