"""`ilc-pin view` and `ilc-pin export-html`: output, errors, and the server's life cycle
(127.0.0.1 only, next port when busy, gone after Ctrl-C, SIGTERM or SIGKILL of the viewer)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from conftest import free_port, process_running, read_line

from ilc_pin.cli import main
from ilc_pin.viewer import MeshcatServer

REPO = Path(__file__).resolve().parent.parent


def _gone_within(pid: int, seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while process_running(pid):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def _listen_addresses(port: int) -> set[str]:
    """Local addresses of the sockets listening on `port` (from /proc/net/tcp, tcp6)."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            address, hex_port = local.rsplit(":", 1)
            if state == "0A" and int(hex_port, 16) == port:
                found.add(address)
    return found


class ViewProcess:
    """`python -m ilc_pin view ...` in a subprocess, read until it prints its URL."""

    def __init__(self, *args: str) -> None:
        env = dict(os.environ, PYTHONPATH=str(REPO))
        self.proc = subprocess.Popen([sys.executable, "-m", "ilc_pin", "view", *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, env=env, cwd=REPO)
        self.lines: list[str] = []
        while not self.lines or not self.lines[-1].startswith("open "):
            line = read_line(self.proc.stdout, 60)
            assert line, f"view exited: {self.lines} {self.proc.stderr.read()}"
            self.lines.append(line.strip())
        words = self.lines[-1].split()
        self.url = words[1]
        self.server_pid = int(words[words.index("pid") + 1].rstrip(";"))

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(5)
        if process_running(self.server_pid):  # a failed test must not leave its server behind
            os.kill(self.server_pid, signal.SIGKILL)
        self.proc.stdout.close()
        self.proc.stderr.close()


@pytest.fixture
def planar(made_run) -> Path:
    return made_run("planar_joint")


def test_view_serves_on_127_0_0_1_only_and_ctrl_c_stops_it_and_its_server(planar) -> None:
    view = ViewProcess(str(planar), "--port", str(free_port()), "--iterations", "0,2")
    try:
        port = int(view.url.split(":")[2].split("/")[0])
        assert view.url.startswith("http://127.0.0.1:")
        assert _listen_addresses(port) == {"0100007F"}  # 127.0.0.1, nothing else
        assert b"MeshCat" in urllib.request.urlopen(view.url, timeout=5).read()
        assert "Iterations 0 (J = " in view.lines[0] and ", 2 (J = " in view.lines[0]
        view.proc.send_signal(signal.SIGINT)
        assert view.proc.wait(10) == 0
        assert _gone_within(view.server_pid, 3)
    finally:
        view.stop()


def test_a_busy_port_moves_to_the_next_and_says_so(planar) -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))  # a port the system picks, then taken
        busy.listen()
        port = busy.getsockname()[1]
        view = ViewProcess(str(planar), "--port", str(port))
        try:
            busy_line = next(line for line in view.lines if "busy" in line)
            used = int(busy_line.rsplit(" ", 1)[1])
            assert busy_line == f"port {port} is busy: using port {used}" and used > port
            assert view.url == f"http://127.0.0.1:{used}/static/"
        finally:
            view.stop()


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_killing_the_viewer_does_not_leave_its_server_behind(planar, sig) -> None:
    view = ViewProcess(str(planar), "--port", str(free_port()))
    try:
        assert process_running(view.server_pid)
        view.proc.send_signal(sig)
        view.proc.wait(5)
        assert _gone_within(view.server_pid, 3), f"server {view.server_pid} orphaned"
    finally:
        view.stop()


def test_the_server_is_gone_after_stop_and_two_servers_take_two_ports() -> None:
    port = free_port()
    with MeshcatServer(port) as first, MeshcatServer(port) as second:
        assert port <= first.port < second.port  # (port, port + 1) unless others are busy
        pids = first.pid, second.pid
    assert pids[0] and pids[1] and not process_running(pids[0]) and not process_running(pids[1])


def test_export_html_writes_a_page_and_says_what_it_shows(planar, tmp_path, capsys) -> None:
    out = tmp_path / "sub" / "replay.html"
    assert main(["export-html", str(planar), "-o", str(out), "--iterations", "0,last"]) == 0
    text = out.read_text()
    assert "ilcReplay" in text and "iteration 3 (J = " in text
    printed = capsys.readouterr().out
    assert "planar_joint: planar_2link, joint-space run, traced frame 'ee'" in printed
    assert f"wrote {out}" in printed


@pytest.mark.parametrize("args, message", [
    (["RUN", "--iterations", "0,9"], "iteration 9 is out of range; this run has 4 finished "
                                     "trials: valid iterations are 0 to 3"),
    (["MISSING"], "does not exist"),
    (["RUN", "--frame", "tip"], "frame 'tip' not in robot 'planar_2link'"),
    (["RUN", "--speed", "0"], "--speed must be between 0.01 and 100"),
])
def test_bad_input_prints_one_paragraph_and_exits_2(planar, tmp_path, capsys, args,
                                                    message) -> None:
    args = [str(planar) if a == "RUN" else str(tmp_path / "x") if a == "MISSING" else a
            for a in args]
    for command in (["export-html", *args, "-o", str(tmp_path / "r.html")], ["view", *args]):
        assert main(command) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and message in err and "Traceback" not in err


def test_the_commands_have_help_with_examples(capsys) -> None:
    for command in ("view", "export-html"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        assert "examples:" in capsys.readouterr().out
