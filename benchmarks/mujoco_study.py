"""ILC on MuJoCo robots the learner does not know exactly (issue 11, point 4).

    PYTHONPATH=. python benchmarks/mujoco_study.py [--out runs/mujoco_study]

Configs: configs/robot/ur5_mujoco_position.yaml (UR5, position channel, MuJoCo servo
gains 20 % below the learner's servo model, armature 0.1 kg m^2, friction loss 0.5 N m)
and configs/robot/panda_mujoco_torque.yaml (Panda, torque channel, gravity compensated by
the robot, joint friction and armature). Each is learned with its norm-optimal update and
with law 2.b (the gains the robot configs of issue 10 name), on the MuJoCo plant and, as
a reference, on the Pinocchio plant with the learner's exact model (`plant` removed).
Every run stops at J < 1e-6 rad^2 or after 60 updates (or on divergence / a stop rule).

Writes OUT/table.md (printed too), OUT/study.json and OUT/J_<config>.png (J per trial).
Needs the extra ilc_pin[mujoco].
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from ilc_pin.config.sections import Config, PlantCfg, UpdateCfg, load_config  # noqa: E402
from ilc_pin.experiment import build_experiment  # noqa: E402

CONFIGS = {"UR5, position channel": REPO / "configs/robot/ur5_mujoco_position.yaml",
           "Panda, torque channel": REPO / "configs/robot/panda_mujoco_torque.yaml"}
#: Law 2.b's gains, from configs/robot/ur5_position_circle.yaml and panda_torque_circle.yaml.
LAW_2B = {
    "ur5": UpdateCfg(law=2, operator="b", Lp=0.5, Lv=0.01),
    "panda": UpdateCfg(law=2, operator="b", Lp=[53.0, 155.0, 98.0, 96.0, 4.3, 5.4, 0.67],
                       Lv=[13.3, 38.8, 24.6, 23.9, 1.1, 1.35, 0.17]),
}
TOLERANCE, MAX_UPDATES = 1e-6, 60


def variant(cfg: Config, law: str, plant: str) -> Config:
    updates = list(cfg.learning.updates) if law == "norm-optimal" else [LAW_2B[cfg.robot.source]]
    learning = cfg.learning.replace(update={"updates": updates})
    stop = cfg.stop.replace(update={"tolerance": TOLERANCE, "max_iterations": MAX_UPDATES})
    change = {"learning": learning, "stop": stop}
    if plant == "Pinocchio, exact model":
        change["plant"] = PlantCfg()
    return cfg.replace(update=change)


def run(cfg: Config, out: Path) -> dict:
    if out.exists():
        shutil.rmtree(out)
    exp = build_experiment(cfg)
    start = time.perf_counter()
    summary = exp.loop.run(out, cfg.resolved())
    seconds = time.perf_counter() - start
    J = summary["J"]
    below = next((i for i, j in enumerate(J) if j is not None and j < TOLERANCE), None)
    return {"J": J, "trials_to_tol": below, "stop_reason": summary["stop_reason"],
            "seconds": seconds, "seconds_per_trial": seconds / max(len(J), 1),
            "purposes": summary.get("purposes") or ["learning"] * len(J)}


def table(rows: list[dict]) -> str:
    lines = ["| robot | plant | law | trials to J < 1e-6 | J trial 0 | final J | stop | s/trial |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        J = r["J"]
        last = next((j for j in reversed(J) if j is not None), None)
        reached = "not reached" if r["trials_to_tol"] is None else str(r["trials_to_tol"])
        lines.append(f"| {r['robot']} | {r['plant']} | {r['law']} | {reached} | "
                     f"{J[0]:.2e} | {last:.2e} | {r['stop_reason']} | "
                     f"{r['seconds_per_trial']:.2f} |")
    return "\n".join(lines)


def figure(rows: list[dict], robot: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for r in rows:
        if r["robot"] != robot:
            continue
        J = [float("nan") if j is None else j for j in r["J"]]
        style = "-" if r["plant"] == "MuJoCo" else ":"
        ax.semilogy(range(len(J)), J, style, marker="o", ms=3, label=f"{r['law']}, {r['plant']}")
    ax.axhline(TOLERANCE, color="grey", lw=0.8)
    ax.set_xlabel("trial")
    ax.set_ylabel("J [rad$^2$]")
    ax.set_title(robot)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="runs/mujoco_study", type=Path)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for robot, path in CONFIGS.items():
        cfg = load_config(path)
        for plant in ("MuJoCo", "Pinocchio, exact model"):
            for law in ("norm-optimal", "2.b"):
                name = f"{cfg.name}_{law}_{plant.split(',')[0]}".replace(" ", "").replace(".", "")
                result = run(variant(cfg, law, plant), args.out / name)
                rows.append({"robot": robot, "plant": plant, "law": law} | result)
                print(f"{robot:24s} {plant:24s} {law:14s} trials to tol: "
                      f"{result['trials_to_tol']}  ({result['stop_reason']}, "
                      f"{result['seconds']:.1f} s)", flush=True)
    text = table(rows)
    print("\n" + text)
    (args.out / "table.md").write_text(text + "\n")
    (args.out / "study.json").write_text(json.dumps(rows, indent=1))
    for robot, path in CONFIGS.items():
        figure(rows, robot, args.out / f"J_{path.stem}.png")


if __name__ == "__main__":
    main()
