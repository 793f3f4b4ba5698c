"""Model-free gradient ILC against norm-optimal ILC and law 2.b on a badly wrong model
(issue 23, point 2).

    PYTHONPATH=. python benchmarks/model_free_study.py [--out runs/model_free_study]

Plants: the MuJoCo robots of benchmarks/mujoco_study.py, configs/robot/ur5_mujoco_position.yaml
(UR5, position channel) and configs/robot/panda_mujoco_torque.yaml (Panda, torque channel,
gravity by the robot), each the true URDF in MuJoCo (plant.robot) with the friction,
armature and servo differences those configs name. The learner's model has every link's
mass and rotational inertia at 0.5 x the URDF's (robot.inertia). Laws: model-free gradient
ILC (baseline trial: one probe per update; baseline mean: two, as Huo et al.), the
config's norm-optimal update (on the wrong model), and law 2.b with the gains of
benchmarks/mujoco_study.py (constant gains: it never reads the model). Every run stops at
J < 1e-6 rad^2 or after 60 learning updates (or on divergence). "trials" counts every
trial played on the robot, probes included.

Writes OUT/table.md (printed too) and OUT/study.json. Needs the extra ilc_pin[mujoco].
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from ilc_pin.config.sections import Config, InertiaCfg, ModelFreeCfg, load_config  # noqa: E402
from ilc_pin.model.robot import link_inertias, load_robot  # noqa: E402
# the same two MuJoCo configs, law 2.b gains and stop as the study with the URDF's inertias
import mujoco_study  # noqa: E402
from mujoco_study import CONFIGS, LAW_2B, MAX_UPDATES, TOLERANCE  # noqa: E402

LAWS = ("model-free (baseline trial)", "model-free (baseline mean)", "norm-optimal", "2.b")
INERTIA_SCALE = 0.5


def wrong_model(cfg: Config) -> Config:
    """cfg with the learner's link inertias scaled by INERTIA_SCALE; MuJoCo keeps the URDF."""
    robot = load_robot(cfg.robot.source, locked_joints=cfg.robot.locked_joints)
    links = [name for name, (mass, _) in link_inertias(robot.urdf_path).items() if mass > 0]
    learner = cfg.robot.replace(update={"inertia": [InertiaCfg(link=name, scale=INERTIA_SCALE)
                                                    for name in links]})
    return cfg.replace(update={"robot": learner,
                               "plant": cfg.plant.replace(update={"robot": cfg.robot})})


def variant(cfg: Config, law: str) -> Config:
    if law.startswith("model-free"):
        update = ModelFreeCfg(law="model_free_gradient",
                              baseline="mean" if "mean" in law else "trial")
        updates = [update]
    else:
        updates = (list(cfg.learning.updates) if law == "norm-optimal"
                   else [LAW_2B[cfg.robot.source]])
    stop = cfg.stop.replace(update={"tolerance": TOLERANCE, "max_iterations": MAX_UPDATES})
    return cfg.replace(update={"learning": cfg.learning.replace(update={"updates": updates}),
                               "stop": stop})


def run(cfg: Config, out: Path) -> dict:
    """mujoco_study's run, with the trials counted to J < tolerance among learning trials
    (probes included in the count) and the best learning trial's J."""
    r = mujoco_study.run(cfg, out)
    J, purposes = r["J"], r["purposes"]
    learning = [i for i, p in enumerate(purposes) if p == "learning"]
    below = next((i for i in learning if J[i] is not None and J[i] < TOLERANCE), None)
    finite = [J[i] for i in learning if J[i] is not None]
    return {"J": J, "purposes": purposes, "trials_to_tol": below,
            "learning_to_tol": None if below is None else learning.index(below),
            "best_J": min(finite) if finite else None, "stop_reason": r["stop_reason"],
            "trials": len(J), "seconds": r["seconds"]}


def table(rows: list[dict]) -> str:
    lines = [("| robot | law | trials to J < 1e-6 (probes included) | of them learning trials "
              "| J trial 0 | best J | stop |"), "|---|---|---|---|---|---|---|"]
    for r in rows:
        reached = "not reached" if r["trials_to_tol"] is None else str(r["trials_to_tol"] + 1)
        learn = "-" if r["learning_to_tol"] is None else str(r["learning_to_tol"] + 1)
        best = "-" if r["best_J"] is None else f"{r['best_J']:.2e}"
        lines.append(f"| {r['robot']} | {r['law']} | {reached} | {learn} | {r['J'][0]:.2e} | "
                     f"{best} | {r['stop_reason']} ({r['trials']} trials) |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="runs/model_free_study", type=Path)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for robot, path in CONFIGS.items():
        cfg = wrong_model(load_config(path))
        for law in LAWS:
            name = f"{cfg.name}_{law}".replace(" ", "_").replace("(", "").replace(")", "")
            result = run(variant(cfg, law), args.out / name.replace(".", ""))
            rows.append({"robot": robot, "law": law} | result)
            print(f"{robot:24s} {law:28s} trials to tol: {result['trials_to_tol']}  "
                  f"({result['stop_reason']}, {result['seconds']:.1f} s)", flush=True)
    text = table(rows)
    print("\n" + text)
    (args.out / "table.md").write_text(text + "\n")
    (args.out / "study.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
