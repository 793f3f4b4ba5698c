"""Simulated trials: the plants the learner's commands are played on in `ilc-pin run`.

- `plant`: Pinocchio plants (torque, kinematic); `rollout`: `TrialRunner`, one simulated
  trial; `feedback`: the feedback laws; `channel`: what the learned signal drives (torque,
  a position servo); `conditions`: noise, initial-state errors, disturbances;
- `mujoco_model`, `mujoco_plant`: MuJoCo as the plant; `fast`: the compiled trial loop and
  linearization; `blas`: BLAS threads around long trials.
"""
