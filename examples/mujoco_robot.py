"""A stand-in robot: plays one command of `ilc-pin step` in MuJoCo and logs the trial as a
real robot's logger would.

    python examples/mujoco_robot.py COMMAND.npz MEASURED --robot ur5 [options]

It reads the command file (command.npz of a session: t, command, channel, q_ref, v_ref,
Kp, Kv, q0, v0), starts MuJoCo's arm (the robot's URDF compiled into MuJoCo) at q0, v0,
plays the command at 1 kHz through the robot's own controller -- a torque added to its
joint PD (channel torque), or a joint position servo (channel position), with the gains of
the command file scaled by --gain-scale -- and writes the `/joint_states` log: positions
and velocities at --rate Hz with jittered time stamps and a --lead-in of the start pose
held before the motion. MEASURED's extension picks the format: .csv, .npz, .bag (ROS 1),
.mcap or .db3 (a ROS 2 bag folder named after the file), or no extension (a ROS 2 bag
folder at that path, --storage mcap or sqlite3).

What the learner does not know about this robot: --armature, --frictionloss, --damping,
--gain-scale, --noise, and MuJoCo's own integrator and joint model.

As the robot program of `plant.type: external` (`ilc-pin run`), it is called once per
trial with the command and measured paths appended (see docs/guide/mujoco.md, "A MuJoCo
stand-in robot").
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("command", help="the command file (command.npz)")
    p.add_argument("measured", help="where to write the log (.csv, .npz, .bag, .mcap, .db3, "
                                    "or a folder for a ROS 2 bag)")
    p.add_argument("--robot", required=True, help="robot name (ur5, panda, ...) or URDF path")
    p.add_argument("--gravity-compensation", action="store_true",
                   help="the robot adds its own gravity torque (Franka; a PD servo with g(q))")
    p.add_argument("--gain-scale", type=float, default=1.0,
                   help="the robot's feedback/servo gains = this x the command file's Kp, Kv")
    p.add_argument("--armature", type=float, default=0.0, help="joint armature [kg m^2]")
    p.add_argument("--frictionloss", type=float, default=0.0,
                   help="joint Coulomb friction [N m]")
    p.add_argument("--damping", type=float, help="joint viscous damping [N m s/rad] "
                                                 "(default: the URDF's)")
    p.add_argument("--noise", type=float, default=1e-4, help="encoder noise std [rad]")
    p.add_argument("--rate", type=float, default=1000.0, help="log rate [Hz]")
    p.add_argument("--jitter", type=float, default=1e-4, help="time stamp jitter std [s]")
    p.add_argument("--lead-in", type=float, default=0.3,
                   help="logged time [s] before the motion starts")
    p.add_argument("--delay", type=int, default=0,
                   help="log lag behind the command [command samples]")
    p.add_argument("--timestep", type=float, default=1e-3, help="MuJoCo physics step [s]")
    p.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap",
                   help="ROS 2 bag storage for a MEASURED folder")
    p.add_argument("--seed", type=int, default=0, help="noise seed (plus the iteration)")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    from ilc_pin.io.logwriters import write_bag, write_log
    from ilc_pin.sim.mujoco_model import compile_arm
    from ilc_pin.sim.mujoco_plant import MujocoSim, play_command
    from ilc_pin.model.outputs import JointOutput
    from ilc_pin.io.recording import record
    from ilc_pin.model.robot import load_robot
    from ilc_pin.trial import make_trial

    args = parse(argv)
    with np.load(args.command) as z:
        c = {k: z[k] for k in z.files}
    channel, iteration = str(c["channel"]), int(c["iteration"])
    robot = load_robot(args.robot)
    names = tuple(str(n) for n in c["joint_names"])
    if tuple(robot.joint_names) != names:
        print(f"error: the command's joints {names} are not robot {args.robot}'s "
              f"{tuple(robot.joint_names)}", file=sys.stderr)
        return 2
    nv = robot.nv
    arm = compile_arm(robot, timestep=args.timestep,
                      gravity_compensation=args.gravity_compensation)
    sim = MujocoSim(arm, np.full(nv, args.armature), np.full(nv, args.frictionloss),
                    None if args.damping is None else np.full(nv, args.damping),
                    q_std=args.noise, seed=args.seed)
    s = args.gain_scale
    phys = play_command(sim, c["t"], c["command"], channel, c["q_ref"], c["v_ref"],
                        s * c["Kp"], s * c["Kv"], c["q0"], c["v0"], iteration)
    if phys.diverged:
        print(f"error: the arm became unstable in MuJoCo during trial {iteration}",
              file=sys.stderr)
        return 1
    t = np.arange(len(phys.q)) * sim.timestep
    zero = np.zeros((len(t), 2 * nv))
    trial = make_trial(iteration, t, phys.q_meas, phys.v_meas, phys.tau, 0 * phys.tau, phys.tau,
                       zero, JointOutput(nv))
    dT = float(c["t"][1] - c["t"][0])
    log = record(trial, names, rate_hz=args.rate, jitter=args.jitter, lead_in=args.lead_in,
                 delay_samples=int(round(args.delay * dT / sim.timestep)), noise_std=0.0,
                 seed=args.seed + iteration, velocity=True)
    out = Path(args.measured)
    written = (write_bag(out, log, args.storage) if out.suffix == "" else write_log(out, log))
    print(f"trial {iteration} ({channel}): played {len(c['t'])} samples in MuJoCo at "
          f"{1 / sim.timestep:g} Hz; log of {len(log.t)} samples at {args.rate:g} Hz -> "
          f"{written}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
