"""The move to q0 through franky-control (`plant.franka.homing: franky`), run as a child
process: franky-control bundles its own libfranka, which cannot be loaded next to
pylibfranka's in one process, so the Franka plant (`franka.py`) releases its pylibfranka
connection, runs this module, and connects again for the trial.

    python -m ilc_pin.session.franky_home HOST REALTIME SPEED RECOVER TOLERANCE SETTLE Q0...

HOST the FCI address; REALTIME `enforce` or `ignore`; SPEED franky's relative dynamics
factor (0, 1] (the fraction of the arm's velocity, acceleration and jerk limits);
RECOVER 1 to run libfranka's automatic error recovery first; TOLERANCE [rad]; SETTLE [s]
the longest wait at q0 for the arm to come to rest (|q_dot| below REST_SPEED for
REST_READS reads in a row, and |q - q0| at most TOLERANCE / 2); Q0 the 7 joint positions
[rad].

franky's JointMotion (a time-optimal ruckig path on the robot's joint position
interface) ends when its path does; the arm lags it by up to a few hundredths of a radian
then (measured on franky-sim), so the module waits at q0 until the arm is at rest.

Prints one JSON line: {"q": [7], "dq": [7], "move_s": wall time of the motion,
"settle_s": wall time of the wait} and exits 0; or prints {"error": libfranka's or
franky's message} and exits 1.
"""

from __future__ import annotations

import json
import sys
import time

#: "At rest": |q_dot| below this [rad/s] for REST_READS reads of the state, READ_PERIOD apart.
REST_SPEED = 2e-3
REST_READS = 20
READ_PERIOD = 0.005


def home(host: str, realtime: str, speed: float, recover: bool, tolerance: float,
         settle: float, q0: list[float]) -> dict[str, object]:
    """Move to q0 with franky-control and wait there at rest; the state it ends in."""
    import franky

    rt = franky.RealtimeConfig.Enforce if realtime == "enforce" else \
        franky.RealtimeConfig.Ignore
    robot = franky.Robot(host, realtime_config=rt)
    if recover:
        robot.recover_from_errors()
    robot.relative_dynamics_factor = speed
    start = time.perf_counter()
    robot.move(franky.JointMotion(q0))
    moved = time.perf_counter()
    rest = 0
    while time.perf_counter() - moved < settle:
        state = robot.state
        q, dq = [float(x) for x in state.q], [float(x) for x in state.dq]
        err = max(abs(a - b) for a, b in zip(q, q0))
        rest = rest + 1 if max(abs(x) for x in dq) < REST_SPEED else 0
        if rest >= REST_READS and err <= tolerance / 2:
            break
        time.sleep(READ_PERIOD)
    state = robot.state
    return {"q": [float(x) for x in state.q], "dq": [float(x) for x in state.dq],
            "move_s": moved - start, "settle_s": time.perf_counter() - moved}


def main(argv: list[str]) -> int:
    host, realtime, speed, recover, tolerance, settle, *q0 = argv
    try:
        out = home(host, realtime, float(speed), recover == "1", float(tolerance),
                   float(settle), [float(x) for x in q0])
    except Exception as exc:  # libfranka's and franky's own errors, reported by the parent
        print(json.dumps({"error": f"{type(exc).__name__}: {exc}"}))
        return 1
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
