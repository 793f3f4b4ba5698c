"""A Franka arm as the robot of `ilc-pin run` (`plant.type: franka`), driven through
libfranka (`pylibfranka`, optional extra ilc_pin[franka]).

Every trial goes through the session of `ilc-pin step` like an external robot's
(`external.run_external`: safety gate before every command, stop rules, resume, folder
format, lock); this module is the player that plays one command on the arm:

1. before the trial: libfranka's automatic error recovery (`recover`), then a move to q0
   in torque control: a quintic joint path timed for `speed_factor` of the arm's velocity
   and acceleration limits, tracked with the stiffness and damping of Franka's joint
   impedance example (`HOME_K`, `HOME_D`), and a wait at q0 (with an
   integral term that clears the static error joint friction leaves) until the arm is at
   rest; if it is not within `start_tolerance` of q0 by `settle_time`, the trial is not
   played and the run stops saying by how much it missed;
2. the trial: a 1 kHz callback, indexed by the ROBOT's time stamp (never the wall clock),
   sends tau_k = command_k + Kp (q_ref_k - q) + Kv (v_ref_k - q_dot) (torque interface;
   gravity is the robot's own) or the same with the impedance gains plus the robot
   model's Coriolis torque (joint_impedance); per tick only look-ups in precomputed arrays.
   Every robot state is recorded (q, dq, tau_J, the robot time, the torque sent and the
   callback's own time); a missed 1 ms cycle (a robot time step of more than 1 ms) and an
   extra one (a repeated time stamp) are counted; a trial that misses more than
   `max_missed_run` in a row is kept aside (robot/trial_<i>_attempt<k>_states.npz) and
   played again, at most `retries` times;
3. after it: the raw states go to robot/trial_<i>_states.npz, and the trial on the
   learning grid (sample k = robot time k dT after the trial's first state) to the session
   as a measured log (t, q, v = dq, u = the torque sent, command_t0 = 0).

A libfranka exception (a reflex, a lost connection, a rejected command) raises
`RobotFailed` with libfranka's own message: the run stops as `robot_failed`, every
finished trial kept, and `--resume` plays the pending command again.
"""

from __future__ import annotations

import gc
import importlib
import json
import logging
import os
import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from ilc_pin.config.sections import Config, FrankaCfg
from ilc_pin import errors
from ilc_pin.errors import ConfigError
from ilc_pin.io.measured import MeasuredLog
from ilc_pin.session.external import ROBOT_DIR, Command, RobotFailed

log = logging.getLogger(__name__)

#: libfranka's FCI port (fixed: libfranka connects to no other).
FCI_PORT = 1337
#: The period of the FCI control loop [s].
PERIOD = 0.001
#: FR3 joint velocity [rad/s] and acceleration [rad/s^2] limits (Franka's datasheet); the
#: move to q0 uses `speed_factor` of them.
V_MAX = np.array([2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26])
A_MAX = np.array([10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0])
#: Joint stiffness [N m/rad] and damping [N m s/rad] of the move to q0: those of Franka's
#: joint impedance example (the trial's own gains can be too soft on the wrist: friction
#: leaves a 40 N m/rad joint 10 mrad off).
HOME_K = np.array([600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0])
HOME_D = np.array([50.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0])
#: Integral gain of the move to q0, per second, as a multiple of the stiffness; and the largest
#: integral torque [N m] (above a joint's friction, below anything that could hurt).
KI_PER_KP = 10.0
I_MAX = 5.0
#: "At rest": |q_dot| below this [rad/s] for REST_TICKS ticks in a row.
REST_SPEED = 2e-3
REST_TICKS = 50
#: The Coriolis torque added on the torque interface: none (joint_impedance adds the arm model's).
ZERO = (0.0,) * 7


def import_client(client: str = "pylibfranka") -> ModuleType:
    """The libfranka binding, or a ConfigError naming the extra that installs it."""
    try:
        return importlib.import_module(client)
    except ImportError as exc:
        raise ConfigError(
            f"'plant.type': franka drives the arm through libfranka's Python binding "
            f"'{client}', which is not installed ({exc}). Install the optional extra: "
            "pip install 'ilc_pin[franka]' (it installs pylibfranka); to test "
            "without an arm, 'ilc_pin[test]' adds the franky-sim simulator") from None


def check_franky() -> None:
    """ConfigError naming the extra unless franky-control imports, tried in a child process
    (its libfranka cannot be loaded next to pylibfranka's in this one)."""
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-c", "import franky"], capture_output=True,
                       text=True, timeout=60)
    if r.returncode != 0:
        last = (r.stderr.strip().splitlines() or [f"exit code {r.returncode}"])[-1]
        raise ConfigError(
            "'plant.franka.homing': franky moves the arm to q0 with franky-control, which "
            f"cannot be imported ({errors.cut(last)}). Install the optional extra: pip "
            "install 'ilc_pin[franka]' (it installs pylibfranka and franky-control), or set "
            "plant.franka.homing: torque")


def check_clients(cfg: Config) -> None:
    """ConfigError naming the extra unless the libraries the config needs are installed:
    the libfranka binding, and franky-control for `homing: franky`."""
    fc = cfg.plant.franka
    assert fc is not None
    import_client(fc.client)
    if fc.homing == "franky":
        check_franky()


def check_config(cfg: Config, nv: int) -> None:
    """What a Franka plant cannot play, as ConfigErrors naming the field."""
    fc = cfg.plant.franka
    assert fc is not None
    if nv != 7:
        raise ConfigError(f"'robot': a Franka arm has 7 joints, the learner's robot has {nv}; "
                          "use a Panda or FR3 model (robot.source: panda)")
    if cfg.channel.type != "torque" or cfg.channel.robot_compensates != ["gravity"]:
        raise ConfigError("'channel': a Franka arm takes joint torques without gravity (it "
                          "adds gravity itself): set channel: {type: torque, "
                          "robot_compensates: [gravity]}")
    if abs(cfg.time.dt - PERIOD) > 1e-12:
        raise ConfigError(f"'time.dt' is {cfg.time.dt:g} s; a Franka arm's control loop runs "
                          f"at 1 kHz: set time.dt: {PERIOD}")
    if fc.interface == "joint_impedance":
        fb = cfg.feedback
        same = (fb.type == "pd" and isinstance(fb.Kp, list) and isinstance(fb.Kv, list)
                and np.allclose(np.asarray(fb.Kp, float), fc.stiffness)
                and np.allclose(np.asarray(fb.Kv, float), fc.damping))
        if not same:
            raise ConfigError("'plant.franka.stiffness': with interface joint_impedance the "
                              "learner's closed-loop model is the impedance itself: set "
                              f"feedback: {{type: pd, Kp: {fc.stiffness}, Kv: {fc.damping}}}")
        if len(fc.stiffness or ()) != 7 or len(fc.damping or ()) != 7:
            raise ConfigError("'plant.franka.stiffness' and 'damping' need 7 values each")


def check_reachable(host: str, timeout: float) -> None:
    """RobotFailed within `timeout` s when nothing accepts a connection at host:1337."""
    try:
        with socket.create_connection((host, FCI_PORT), timeout=timeout):
            pass
    except OSError as exc:
        why = "no answer" if isinstance(exc, TimeoutError) else str(exc)
        raise RobotFailed(
            f"no FCI server at {host}:{FCI_PORT} ({why} within {timeout:g} s): check "
            "plant.franka.host, that the arm is on, unlocked and in FCI mode (Desk), or "
            "start the simulator (franky-sim --hostname HOST -s mujoco)") from None


#: The handshake probe: connect with libfranka in a child process, which can be stopped
#: (libfranka's own connect holds the interpreter and waits without a limit for a server that
#: accepts the connection and never answers).
PROBE = ("import sys, {client} as f\n"
         "try:\n    f.Robot(sys.argv[1], f.RealtimeConfig.kIgnore)\n"
         "except Exception as e:\n    print(e); sys.exit(1)\n")


def check_handshake(host: str, timeout: float, client: str = "pylibfranka") -> None:
    """RobotFailed (with libfranka's message) unless libfranka connects to host within
    `timeout` s (a few tenths more for starting the child)."""
    import subprocess
    import sys

    argv = [sys.executable, "-c", PROBE.format(client=client), host]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        out, _ = proc.communicate(timeout=timeout + 2.0)  # + the child's import of libfranka
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise RobotFailed(
            f"{host}:{FCI_PORT} accepts connections but libfranka's handshake got no answer "
            f"within {timeout:g} s: is it a Franka arm (or franky-sim)? Check "
            "plant.franka.host") from None
    if proc.returncode != 0:
        raise RobotFailed(f"libfranka cannot connect to {host}: {out.strip()}")


def quintic_time(dq: np.ndarray, speed: float) -> float:
    """Duration [s] of a rest-to-rest quintic over joint distances dq (7,) [rad] whose peak
    velocity (15/8 |dq| / T) and acceleration (5.77 |dq| / T^2) stay within `speed` of the
    arm's limits; at least 0.2 s."""
    d = np.abs(dq)
    T = max(float(np.max(1.875 * d / (speed * V_MAX))),
            float(np.max(np.sqrt(5.7735 * d / (speed * A_MAX)))), 0.2)
    return T


@dataclass
class Recording:
    """Every robot state of one trial as the callback saw it (M ticks): time (M,) [s] the
    robot's stamp; q, dq, tau_J (M, 7) [rad, rad/s, N m] (tau_J includes gravity); tau (M, 7)
    [N m] the torque sent (without gravity); tick (M,) [s] the callback's own time, from
    the state read to the command handed to libfranka (its sending excluded); index (M,)
    the grid sample each state was read as."""

    time: list[float] = field(default_factory=list)
    q: list[Any] = field(default_factory=list)
    dq: list[Any] = field(default_factory=list)
    tau_J: list[Any] = field(default_factory=list)
    tau: list[list[float]] = field(default_factory=list)
    tick: list[float] = field(default_factory=list)
    index: list[int] = field(default_factory=list)
    #: wall and robot time [s] of the move to q0 (home_*) and wall time of the trial
    timing: dict[str, float] = field(default_factory=dict)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(getattr(self, k), float) for k in
                ("time", "q", "dq", "tau_J", "tau", "tick")} | {
                "index": np.asarray(self.index, int)} | {
                k: np.float64(v) for k, v in self.timing.items()}


def cycles(index: np.ndarray, N: int) -> tuple[int, int]:
    """(missed, extra) 1 ms cycles of a trial whose states were read as grid samples
    `index`: missed = samples 0..N never read; extra = states read for a sample already
    read."""
    seen = np.unique(index[(index >= 0) & (index <= N)])
    return int(N + 1 - len(seen)), int(len(index) - len(seen))


def longest_gap(index: np.ndarray, N: int) -> int:
    """The longest run of consecutive grid samples 0..N never read (missed cycles)."""
    read = np.zeros(N + 1, bool)
    inside = index[(index >= 0) & (index <= N)]
    read[inside] = True
    edges = np.diff(np.concatenate([[0], (~read).astype(int), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return int((ends - starts).max()) if len(starts) else 0


@contextmanager
def realtime_priority(priority: int, enforce: bool, warn: bool = True,
                      awake: bool = True) -> Iterator[int]:
    """Run the block under SCHED_FIFO at `priority` (1-99) and give back the priority it
    got: `priority`, or 0 where the operating system refuses (then RobotFailed if
    `enforce`, else a warning if `warn`). At realtime priority and with `awake` the CPUs
    are also kept out of deep idle states (`hold_cpu_latency`). The previous policy is
    restored after the block, so the learning update between trials never runs at
    realtime priority."""
    if priority == 0:
        yield 0
        return
    refused = None
    try:
        before = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except AttributeError:  # no SCHED_FIFO on this operating system
        refused = "this operating system has no SCHED_FIFO"
    except OSError as exc:
        refused = str(exc)
    if refused is not None:
        how = ("run as root, or allow realtime priorities (an `rtprio 99` line for your user "
               "in /etc/security/limits.conf, then log in again)")
        if enforce:
            raise RobotFailed(
                f"cannot run the 1 kHz loop at realtime priority {priority} ({refused}): "
                f"{how}; or set plant.franka.priority: 0 (normal scheduling, only for a "
                "simulator)")
        if warn:
            log.warning("the 1 kHz loop runs at normal priority: realtime priority %d was "
                        "refused (%s); %s", priority, refused, how)
        yield 0
        return
    qos = hold_cpu_latency() if awake else None
    try:
        yield priority
    finally:
        if qos is not None:
            os.close(qos)
        os.sched_setscheduler(0, before[0], before[1])


#: The kernel's PM QoS interface: while a process holds it open with a value written, no
#: CPU enters an idle state whose wake-up takes longer than that many microseconds.
CPU_LATENCY = "/dev/cpu_dma_latency"


def hold_cpu_latency() -> int | None:
    """Ask the kernel to keep every CPU out of deep idle states (a latency of 0 us through
    PM QoS, as realtime test tools such as cyclictest do) until the returned descriptor is
    closed; None where the interface is missing or not writable (nothing else changes).
    A CPU that idles shallowly wakes the 1 kHz loop with warm caches: against franky-sim
    on an otherwise idle machine the tick's p99.9 was 86-111 us with it, 123-959 us
    without (docs/guide/franka.md)."""
    import struct

    try:
        fd = os.open(CPU_LATENCY, os.O_WRONLY)
    except OSError as exc:
        log.debug("no PM QoS request (%s): CPUs may idle deeply between ticks", exc)
        return None
    try:
        os.write(fd, struct.pack("i", 0))
    except OSError:
        os.close(fd)
        return None
    return fd


class FrankaArm:
    """The player of `plant.type: franka`: `arm(command)` homes the arm to the command's
    q0, plays it and returns the measured log; `close()` (or `with`) releases the arm."""

    def __init__(self, cfg: FrankaCfg, joint_names: tuple[str, ...], out_dir: Path) -> None:
        self.cfg = cfg
        self.names = joint_names
        self.out_dir = Path(out_dir)
        self.plf = import_client(cfg.client)
        self.robot: Any = None
        self.model: Any = None
        self._warned = False  # the warning that realtime priority was refused, given

    def __enter__(self) -> FrankaArm:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.robot = self.model = None  # libfranka disconnects when the Robot is freed

    # ---- one trial ----------------------------------------------------------------------
    def __call__(self, command: Command) -> MeasuredLog:
        try:
            return self._play(command)
        except RobotFailed:
            self.close()
            raise
        except Exception as exc:
            if not self._from_libfranka(exc):
                raise  # a bug here is not the robot's failure
            self.close()  # a broken connection is not reused: the next trial reconnects
            raise RobotFailed(f"trial {command.iteration}: {exc}") from exc

    def _from_libfranka(self, exc: Exception) -> bool:
        """libfranka's exceptions: its classes, or a RuntimeError with its message prefix."""
        names = ("FrankaException", "NetworkException", "ControlException",
                 "CommandException", "RealtimeException", "InvalidOperationException")
        classes = tuple(c for c in (getattr(self.plf, n, None) for n in names)
                        if isinstance(c, type))
        return isinstance(exc, classes) or (isinstance(exc, RuntimeError)
                                            and str(exc).startswith("libfranka"))

    def _connect(self) -> None:
        if self.robot is not None:
            return
        c, plf = self.cfg, self.plf
        check_reachable(c.host, c.connect_timeout)
        check_handshake(c.host, c.connect_timeout, c.client)
        rt = plf.RealtimeConfig.kEnforce if c.realtime == "enforce" else \
            plf.RealtimeConfig.kIgnore
        try:
            self.robot = plf.Robot(c.host, rt)
        except plf.RealtimeException as exc:
            raise RobotFailed(f"{exc}: a real arm needs a realtime kernel (PREEMPT_RT); for "
                              "a simulator set plant.franka.realtime: ignore") from None
        self.model = self.robot.load_model() if c.interface == "joint_impedance" else None

    def _play(self, command: Command) -> MeasuredLog:
        """Play the command; again (from the move to q0) while a trial misses more than
        `max_missed_run` consecutive cycles, at most `retries` times."""
        c = self.cfg
        for attempt in range(c.retries + 1):
            rec = self._attempt(command)
            N = len(command.command)
            gap = longest_gap(np.asarray(rec.index, int), N)
            if gap <= c.max_missed_run:
                return self._measured(command, rec)
            self._store(command, rec, f"_attempt{attempt}")
            log.warning("trial %d: %d consecutive 1 ms cycles missed (plant.franka."
                        "max_missed_run %d): playing it again", command.iteration, gap,
                        c.max_missed_run)
        raise RobotFailed(
            f"trial {command.iteration}: the callback missed {gap} consecutive 1 ms cycles "
            f"in each of {c.retries + 1} attempts (plant.franka.max_missed_run "
            f"{c.max_missed_run}): the client was not scheduled in time. On a real arm use "
            "a PREEMPT_RT kernel (realtime: enforce) and a quiet control PC; on a busy "
            f"machine raise plant.franka.retries. Raw states in {ROBOT_DIR}/")

    def _attempt(self, command: Command) -> Recording:
        c = self.cfg
        wall = time.perf_counter()
        if c.homing == "franky":
            self._home_franky(command.q0)
        self._connect()
        if c.recover and c.homing == "torque":
            self.robot.automatic_error_recovery()
        ctl = self.robot.start_torque_control()
        Kp, Kv = np.asarray(command.Kp, float), np.asarray(command.Kv, float)
        if c.interface == "joint_impedance":
            Kp, Kv = np.diag(c.stiffness), np.diag(c.damping)
        with realtime_priority(c.priority, c.realtime == "enforce", warn=not self._warned,
                               awake=c.keep_cpus_awake) as priority:
            self._warned = self._warned or priority < c.priority
            if c.homing == "torque":
                self._home(ctl, command.q0, np.diag(HOME_K), np.diag(HOME_D))
            else:
                self._start_at(ctl, command.q0)
            home_wall = time.perf_counter() - wall
            collecting = gc.isenabled()
            gc.disable()  # no collector pause inside the 1 kHz loop (it allocates little)
            try:
                rec = self._trial(ctl, command, Kp, Kv)
            finally:
                if collecting:
                    gc.enable()
        rec.timing = {"home_wall_s": home_wall, "home_robot_s": self._home_robot,
                      "trial_wall_s": time.perf_counter() - wall - home_wall,
                      "priority": float(priority)}
        return rec

    def _home_franky(self, q0: np.ndarray) -> None:
        """The move to q0 through franky-control's JointMotion, in a child process
        (`franky_home.py`); the pylibfranka connection is released for it."""
        import subprocess
        import sys

        c = self.cfg
        self.close()
        argv = [sys.executable, str(Path(__file__).with_name("franky_home.py")), c.host,
                c.realtime, f"{c.speed_factor:.17g}", "1" if c.recover else "0",
                f"{c.start_tolerance:.17g}", f"{c.settle_time:.17g}",
                *(f"{x:.17g}" for x in q0)]
        # the longest move (every joint across its whole range) at the speed factor, twice,
        # plus the wait at q0 and the child's start
        limit = 2.0 * quintic_time(np.full(7, 2 * np.pi), c.speed_factor) + c.settle_time + 15.0
        try:
            r = subprocess.run(argv, capture_output=True, text=True, timeout=limit)
        except subprocess.TimeoutExpired:
            raise RobotFailed(f"the move to q0 through franky-control did not end within "
                              f"{limit:.0f} s; check the arm and plant.franka.host") from None
        try:
            out = json.loads(r.stdout.strip().splitlines()[-1])
        except (IndexError, ValueError):
            out = {"error": errors.cut(r.stderr.strip() or f"exit code {r.returncode}")}
        if "error" in out:
            raise RobotFailed(f"the move to q0 through franky-control failed: {out['error']}")
        self._home_robot = float("nan")  # the move is outside pylibfranka's robot time
        log.info("trial move to q0 through franky-control: %.2f s, then %.2f s at rest",
                 float(out["move_s"]), float(out["settle_s"]))

    def _start_at(self, ctl: Any, q0: np.ndarray) -> None:
        """After a move to q0 outside this control (franky-control): the trial starts from
        the first state of the torque control, which must be at rest within the start
        tolerance."""
        state, _ = ctl.readOnce()
        q, dq = np.array(state.q), np.array(state.dq)
        self._check_start(ctl, q0, q, dq, np.diag(HOME_K), np.diag(HOME_D))
        self._held = np.zeros(7)
        self._state = state

    def _check_start(self, ctl: Any, q0: np.ndarray, q: np.ndarray, dq: np.ndarray,
                     Kp: np.ndarray, Kv: np.ndarray) -> None:
        """RobotFailed, after a last command that holds the arm, unless it is within the
        start tolerance of q0 and at rest."""
        c = self.cfg
        err = float(np.max(np.abs(q0 - q)))
        if err > c.start_tolerance or np.max(np.abs(dq)) > 10 * REST_SPEED:
            j = int(np.argmax(np.abs(q0 - q)))
            ctl.writeOnce(self._finished(Kp @ (q0 - q) - Kv @ dq))
            raise RobotFailed(
                f"the arm did not come to rest at q0: after the move and {c.settle_time:g} s "
                f"at q0 it is {err:.4g} rad from q0 at joint {self.names[j]} (largest speed "
                f"{np.max(np.abs(dq)):.3g} rad/s; plant.franka.start_tolerance "
                f"{c.start_tolerance:g} rad). Check that nothing blocks the arm, or raise "
                "plant.franka.settle_time / start_tolerance")

    def _home(self, ctl: Any, q0: np.ndarray, Kp: np.ndarray, Kv: np.ndarray) -> None:
        """Move to q0 and wait there at rest; RobotFailed if it ends outside the tolerance
        (the control keeps running: the trial follows in the same torque control)."""
        plf, c = self.plf, self.cfg
        state, _ = ctl.readOnce()
        t0, q_start = state.time.to_sec(), np.array(state.q)
        dq_total = q0 - q_start
        T = quintic_time(dq_total, c.speed_factor)
        integral = np.zeros(7)
        rest = 0
        while True:
            tau_s = state.time.to_sec() - t0
            x = min(tau_s / T, 1.0)
            s = x ** 3 * (10 - 15 * x + 6 * x * x)
            ds = 30 * x * x * (1 - x) ** 2 / T
            q_d, v_d = q_start + dq_total * s, dq_total * ds
            q, dq = np.array(state.q), np.array(state.dq)
            e = q_d - q
            if x >= 1.0:  # at q0: the integral clears what friction leaves (no wind-up before)
                integral = np.clip(integral + KI_PER_KP * (Kp @ e) * PERIOD, -I_MAX, I_MAX)
            err = float(np.max(np.abs(q0 - q)))
            rest = rest + 1 if x >= 1.0 and np.max(np.abs(dq)) < REST_SPEED else 0
            at_rest = rest >= REST_TICKS and err <= c.start_tolerance / 2
            if at_rest or tau_s > T + c.settle_time:
                break
            ctl.writeOnce(plf.Torques((Kp @ e + Kv @ (v_d - dq) + integral).tolist()))
            state, _ = ctl.readOnce()
        self._held = integral  # handed to the trial's first ticks, then faded out
        self._home_robot = state.time.to_sec() - t0
        self._check_start(ctl, q0, q, dq, Kp, Kv)
        self._state = state

    def _finished(self, tau: np.ndarray) -> Any:
        cmd = self.plf.Torques(tau.tolist())
        cmd.motion_finished = True
        return cmd

    def _trial(self, ctl: Any, command: Command, Kp: np.ndarray, Kv: np.ndarray
               ) -> Recording:
        """Play the command from the state the homing ended in; one tick per robot state.

        Per tick: tau = base_k - [Kp Kv] [q; q_dot] (+ Coriolis), base_k = command_k +
        Kp q_ref_k + Kv v_ref_k (+ the homing's integral torque, faded out over 0.1 s),
        precomputed; from sample N on, base_N without the command (hold at the end)."""
        N = len(command.command)
        base = np.asarray(command.q_ref, float) @ Kp.T + np.asarray(command.v_ref, float) @ Kv.T
        base[:N] += np.asarray(command.command, float)
        n_fade = min(N, 100)
        base[:n_fade] += np.linspace(1.0, 0.0, n_fade)[:, None] * self._held[None, :]
        return self._ticks(ctl, base, Kp, Kv)

    def _ticks(self, ctl: Any, base: np.ndarray, Kp: np.ndarray, Kv: np.ndarray
               ) -> Recording:
        """The 1 kHz loop: tau_k = base_k - Kp q - Kv q_dot (+ the robot model's Coriolis
        torque in joint impedance), base (N+1, 7) [N m] precomputed.

        Diagonal gains (every shipped config) are applied in plain Python on the state's
        lists: 21 float operations, two to three times faster than the same in numpy on
        arrays of 7, whose call overhead dominates and whose tail grows with it (median 20
        against 38 us, p99.9 90 against 140-280 us measured against franky-sim);
        full matrices take one numpy matrix-vector product per tick."""
        rows, N = base.tolist(), len(base) - 1
        diagonal = not (np.any(Kp - np.diag(np.diag(Kp))) or np.any(Kv - np.diag(np.diag(Kv))))
        kp, kv = np.diag(Kp).tolist(), np.diag(Kv).tolist()
        K = np.ascontiguousarray(np.hstack([Kp, Kv]))
        coriolis = self.model.coriolis if self.model is not None else None
        rec = Recording()
        state = self._state
        t0 = state.time.to_sec()
        perf, array, Torques, joints = time.perf_counter, np.array, self.plf.Torques, range(7)
        ticks, times, index, qs, dqs, taus, tau_Js = (rec.tick, rec.time, rec.index, rec.q,
                                                      rec.dq, rec.tau, rec.tau_J)
        while True:
            start = perf()
            t = state.time.to_sec()
            k = int(round((t - t0) * 1000.0))
            q, dq = state.q, state.dq
            c = coriolis(state) if coriolis is not None else ZERO
            if diagonal:
                row = rows[k if k < N else N]
                tau = [row[i] - kp[i] * q[i] - kv[i] * dq[i] + c[i] for i in joints]
            else:
                tau = (base[k if k < N else N] - K @ array(q + dq) + array(c)).tolist()
            cmd = Torques(tau)
            if k >= N:
                cmd.motion_finished = True
            ticks.append(perf() - start)
            ctl.writeOnce(cmd)
            times.append(t)
            index.append(k)
            qs.append(q)
            dqs.append(dq)
            tau_Js.append(state.tau_J)
            taus.append(tau)
            if k >= N:
                return rec
            state, _ = ctl.readOnce()

    def _store(self, command: Command, rec: Recording, suffix: str = ""
               ) -> tuple[dict[str, np.ndarray], int, int]:
        """Write robot/trial_<i><suffix>_states.npz; (raw arrays, missed, extra)."""
        raw = rec.arrays()
        N = len(command.command)
        missed, extra = cycles(raw["index"], N)
        (self.out_dir / ROBOT_DIR).mkdir(parents=True, exist_ok=True)
        path = self.out_dir / ROBOT_DIR / f"trial_{command.iteration:04d}{suffix}_states.npz"
        np.savez(path, **raw, joint_names=np.array(self.names), missed=missed, extra=extra,
                 longest_gap=longest_gap(raw["index"], N))
        return raw, missed, extra

    def _measured(self, command: Command, rec: Recording) -> MeasuredLog:
        """Store the raw states; the trial on the grid (first state per sample) as a log."""
        raw, missed, extra = self._store(command, rec)
        N = len(command.command)
        tick_us = raw["tick"] * 1e6
        log.info("trial %d on the arm: %d states for %d samples, %d missed and %d extra "
                 "cycles; callback median %.0f us, p99 %.0f us", command.iteration,
                 len(raw["index"]), N + 1, missed, extra, np.median(tick_us),
                 np.percentile(tick_us, 99))
        if missed or extra:
            log.warning("trial %d: %d missed and %d extra 1 ms cycles (robot time stamps); "
                        "the missed samples are interpolated", command.iteration, missed,
                        extra)
        index = raw["index"]
        keep = np.zeros(len(index), bool)
        _, first = np.unique(index, return_index=True)
        keep[first] = True
        keep &= (index >= 0) & (index <= N)
        t = index[keep] * PERIOD
        return MeasuredLog(t, raw["q"][keep], raw["dq"][keep], raw["tau"][keep], self.names,
                           f"franka {self.cfg.host} trial {command.iteration}", 0.0)


def franka_player(cfg: Config, joint_names: tuple[str, ...], out_dir: Path) -> FrankaArm:
    """The player of a config with `plant.type: franka` (ConfigError for what it cannot
    play, or without the client library)."""
    assert cfg.plant.franka is not None
    check_config(cfg, len(joint_names))
    return FrankaArm(cfg.plant.franka, joint_names, out_dir)
