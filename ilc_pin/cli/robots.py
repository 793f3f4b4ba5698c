"""`ilc-pin robots`: every robot a config can name in `robot.source`."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "robots", help="list the robots known by name (planar arms, example-robot-data)",
        description="List every robot `robot.source` accepts by name: the repository's "
        "planar arms and every URDF of the installed example-robot-data, with its degrees "
        "of freedom (joints left active by default), whether the real robot has a floating "
        "base (it is loaded with its root fixed: keep the joints of one chain with "
        "robot.active_joints) and the tool frame. A URDF inside example-robot-data can "
        "also be named by its path relative to its robots/ folder.")
    p.add_argument("names", nargs="*", help="only these robots (default: all)")
    p.set_defaults(func=cmd_robots)


def cmd_robots(args: argparse.Namespace) -> int:
    from ilc_pin.errors import RobotError
    from ilc_pin.model.catalogue import describe
    from ilc_pin.model.registry import known_robot_names, unknown_name_message

    names = args.names or known_robot_names()
    unknown = [n for n in names if n not in known_robot_names()]
    if unknown:
        raise RobotError(unknown_name_message(unknown[0]))
    rows = [describe(n) for n in names]
    width = max(len(r.name) for r in rows)
    print(f"{'name':<{width}}  {'DoF':>3}  {'base':<8}  tool frame  (URDF)  [locked joints]")
    for r in rows:
        dof = "-" if r.dof is None else str(r.dof)
        base = "floating" if r.floating else "fixed"
        if r.problem:
            tail = f"cannot load: {r.problem}"
        else:
            tail = f"{r.tool}  ({r.urdf})"
            if r.locked:
                tail += f"  [locked: {', '.join(r.locked)}]"
            if r.unusable:
                tail += f"\n{'':<{width + 17}}UNUSABLE: {r.unusable}"
        print(f"{r.name:<{width}}  {dof:>3}  {base:<8}  {tail}")
    unusable = sum(1 for r in rows if r.problem or r.unusable)
    if unusable:
        print(f"{unusable} of {len(rows)} cannot be used as they are (cannot load or UNUSABLE: "
              "the URDF fails ilc-pin's checks, with the reason)")
    return 0
