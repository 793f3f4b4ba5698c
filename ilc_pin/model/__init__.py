"""The learner's model of the arm: URDF or registry name -> an immutable Pinocchio model.

- `robot`: `Robot` (M, n, J, J_dot, limits), `load_robot`; `registry`: the named robots;
  `catalogue`: what each registry robot is (`ilc-pin robots`); `urdf_check`, `meshes`: the
  checks a URDF passes before Pinocchio reads it;
- `build`: a config's robot section -> `Robot`, the input limits it sets;
- `gains`: gains and weights from the model (`auto`), config gains as matrices;
- `outputs`, `task`: joint and task-space output maps; `reference`: the reference
  trajectories; `placement`: where the templates put a reference for any arm.
"""
