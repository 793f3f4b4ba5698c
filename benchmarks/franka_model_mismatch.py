"""How far the learner's model of the FR3 configs is from the robot franky-sim simulates.

The learner (configs/robot/fr3_*.yaml) uses example-robot-data's Panda (FER, fingers
locked). franky-sim steps MuJoCo on its FR3 model (franky_sim/assets/fr3.xml: the FR3 with
its hand, joint armature, damping and friction loss) and adds gravity computed by Pinocchio
on its own URDF (fr3_clean.urdf plus the hand's mass at the flange). At 20 joint states
drawn uniformly (seed 0) within the FR3's joint ranges, this prints

- M: the mass matrix of the Panda (Pinocchio) against MuJoCo's (mj_fullM, armature
  included): relative Frobenius error ||M_panda - M_sim|| / ||M_sim||, and per joint the
  ratio of the diagonals;
- gravity the robot leaves: MuJoCo's gravity torque minus the simulator's compensation
  (the learner assumes 0), and the Panda's gravity against the simulator's (what a learner
  that compensated gravity itself would get wrong).

    python benchmarks/franka_model_mismatch.py      (needs franky-sim and mujoco)
"""

from __future__ import annotations

from pathlib import Path

import franky_sim
import mujoco
import numpy as np
import pinocchio as pin
from franky_sim.base_simulator import RobotParameters

from ilc_pin.config.sections import RobotCfg
from ilc_pin.model.build import build_robot

ASSETS = Path(franky_sim.__file__).parent / "assets"
STATES = 20


def sim_gravity_model() -> tuple[pin.Model, pin.Data]:
    """The simulator's gravity model, built as franky_sim.base_simulator does."""
    model = pin.buildModelFromUrdf(str(ASSETS / "fr3_clean.urdf"))
    p = RobotParameters()
    frame = model.frames[model.getFrameId("link8")]
    ee = pin.Inertia(p.ee_mass, np.array(p.ee_com),
                     np.array(p.ee_inertia).reshape((3, 3), order="F"))
    model.inertias[frame.parentJoint] += frame.placement.act(ee)
    model.gravity.linear = np.array(p.gravity)
    return model, model.createData()


def main() -> None:
    xml = (ASSETS / "fr3.xml").read_text().replace(  # meshes where the package has them
        'meshdir="assets"', f'meshdir="{ASSETS / "meshes"}"')
    mj = mujoco.MjModel.from_xml_string(xml)
    md = mujoco.MjData(mj)
    g_model, g_data = sim_gravity_model()
    panda = build_robot(RobotCfg(source="panda"))
    lo, hi = mj.jnt_range[:7, 0], mj.jnt_range[:7, 1]
    rng = np.random.default_rng(0)
    rel_M, ratio, left, g_err, g_sim = [], [], [], [], []
    for _ in range(STATES):
        q = lo + (hi - lo) * rng.random(7)
        md.qpos[:] = 0.0
        md.qpos[:7] = q
        md.qvel[:] = 0.0
        mujoco.mj_forward(mj, md)
        full = np.zeros((mj.nv, mj.nv))
        mujoco.mj_fullM(mj, md, full)
        M_sim = full[:7, :7]
        M_pan = panda.M(q)
        rel_M.append(np.linalg.norm(M_pan - M_sim) / np.linalg.norm(M_sim))
        ratio.append(np.diag(M_pan) / np.diag(M_sim))
        g_comp = pin.computeGeneralizedGravity(g_model, g_data, q).copy()
        g_mj = md.qfrc_bias[:7].copy()  # at zero velocity: the gravity torque
        left.append(g_mj - g_comp)
        g_pan = panda.n(q, np.zeros(7))  # at zero velocity: the gravity torque
        g_err.append(g_pan - g_comp)
        g_sim.append(g_comp)
    rel_M, ratio = np.array(rel_M), np.array(ratio)
    left, g_err, g_sim = np.array(left), np.array(g_err), np.array(g_sim)
    print(f"{STATES} states, uniform in the FR3's joint ranges (seed 0)")
    print(f"M: ||M_panda - M_sim||_F / ||M_sim||_F  median {np.median(rel_M):.3f}, "
          f"max {rel_M.max():.3f}")
    print("M: diagonal ratio M_panda / M_sim per joint (median): "
          + " ".join(f"{x:.2f}" for x in np.median(ratio, axis=0)))
    print("gravity the robot leaves (MuJoCo's minus its compensation), max |.| per joint "
          "[N m]: " + " ".join(f"{x:.3f}" for x in np.abs(left).max(axis=0)))
    print("gravity Panda minus the simulator's, max |.| per joint [N m]: "
          + " ".join(f"{x:.2f}" for x in np.abs(g_err).max(axis=0)))
    print("for scale, the simulator's gravity, max |.| per joint [N m]: "
          + " ".join(f"{x:.2f}" for x in np.abs(g_sim).max(axis=0)))


if __name__ == "__main__":
    main()
