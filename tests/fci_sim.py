"""franky-sim (a Franka FCI simulator this project did not write) in a loopback-only network
namespace, for the tests of the Franka plant.

franky-sim's UDP state socket binds every interface, so it runs inside a network namespace
that has only 127.0.0.1 (`unshare -n`, then `ip link set lo up`); the client (`ilc-pin
run`) joins the same namespace with `nsenter`. Every process is started here and stopped by
its pid (`Namespace.stop`, `Simulator.stop`).
"""

from __future__ import annotations

import os
import select
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

READY = "Connect to the server"
#: The simulator's command, next to this Python.
FRANKY_SIM = str(Path(sys.executable).with_name("franky-sim"))


class Namespace:
    """A loopback-only network namespace held open by a sleeping process (its pid)."""

    def __init__(self) -> None:
        if shutil.which("unshare") is None or shutil.which("nsenter") is None:
            raise RuntimeError("the Franka tests need util-linux's unshare and nsenter")
        self.proc = subprocess.Popen(
            ["unshare", "-n", "sh", "-c", "ip link set lo up && echo up && exec sleep 3600"],
            stdout=subprocess.PIPE, text=True)
        line = _line_within(self.proc, 10.0)
        if line.strip() != "up":
            self.stop()
            raise RuntimeError(f"cannot make a network namespace (unshare -n needs root): "
                               f"{line!r}")

    def argv(self, command: Sequence[str]) -> list[str]:
        """command run inside the namespace (nsenter execs it: its pid is the Popen's)."""
        return ["nsenter", "-t", str(self.proc.pid), "-n", *command]

    def stop(self) -> None:
        _stop(self.proc)


class Simulator:
    """franky-sim (MuJoCo physics) on 127.0.0.1:1337 in `ns`, ready when constructed."""

    def __init__(self, ns: Namespace, log: Path, deadline: float = 60.0) -> None:
        self.log = log
        self.sink = open(log, "w")
        self.proc = subprocess.Popen(
            ns.argv([FRANKY_SIM, "--hostname", "127.0.0.1", "-s", "mujoco"]),
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env=os.environ | {"PYTHONUNBUFFERED": "1"})
        end = time.monotonic() + deadline
        seen = []
        while True:
            line = _line_within(self.proc, end - time.monotonic())
            seen.append(line)
            self.sink.write(line)
            if READY in line:
                break
            if not line:
                self.stop()
                raise RuntimeError(f"franky-sim did not get ready within {deadline:g} s: "
                                   + "".join(seen)[-2000:])
        self.sink.flush()

    @property
    def pid(self) -> int:
        return self.proc.pid

    def kill(self) -> None:
        """Kill it at once (SIGKILL, by pid), as a crash or a cut cable would."""
        os.kill(self.proc.pid, signal.SIGKILL)
        self.proc.wait()

    def stop(self) -> None:
        _stop(self.proc)
        self.sink.close()


def _line_within(proc: subprocess.Popen, timeout: float) -> str:
    """One line of proc's stdout, or '' at its end or after timeout seconds."""
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], max(timeout, 0.0))
    return proc.stdout.readline() if ready else ""


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    if proc.stdout is not None:
        proc.stdout.close()
