"""`ilc-pin view` and `ilc-pin export-html`: output, errors, and the server's life cycle
(127.0.0.1 only, next port when busy, gone after Ctrl-C or SIGTERM)."""

from __future__ import annotations

import signal
import socket
import urllib.request
from pathlib import Path

import pytest
from conftest import ViewProcess

from ilc_pin.cli import main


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


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def planar(made_run) -> Path:
    return made_run("planar_joint")


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 0), (signal.SIGTERM, 128 + 15)],
                         ids=["Ctrl-C", "SIGTERM"])
def test_view_serves_on_127_0_0_1_only_and_a_signal_stops_it(planar, sig, code) -> None:
    view = ViewProcess(str(planar), "--port", "0", "--iterations", "0,2")
    try:
        assert view.url == f"http://127.0.0.1:{view.port}/"
        assert _listen_addresses(view.port) == {"0100007F"}  # 127.0.0.1, nothing else
        page = urllib.request.urlopen(view.url, timeout=10).read()
        assert b"window.ilcData" in page and b'"initial": [0, 2]' in page
        assert "4 trials (stopped: max_iterations)" in view.lines[0]
        assert "showing iterations 0, 2" in view.lines[0]
        view.proc.send_signal(sig)
        assert view.proc.wait(10) == code
        assert _listen_addresses(view.port) == set()
    finally:
        view.stop()


def test_a_busy_port_moves_to_the_next_and_says_so(planar) -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        view = ViewProcess(str(planar), "--port", str(port))
        try:
            busy_line = next(line for line in view.lines if "busy" in line)
            used = int(busy_line.rsplit(" ", 1)[1])
            assert busy_line == f"port {port} is busy: using port {used}" and used > port
            assert view.url == f"http://127.0.0.1:{used}/"
        finally:
            view.stop()


def test_two_viewers_asked_for_the_same_port_get_two_ports(planar) -> None:
    port = _free_port()
    first = ViewProcess(str(planar), "--port", str(port))
    try:
        second = ViewProcess(str(planar), "--port", str(port))
        try:
            assert first.port == port and second.port > port
        finally:
            second.stop()
    finally:
        first.stop()


def test_export_html_writes_a_page_and_says_what_it_shows(planar, tmp_path, capsys) -> None:
    out = tmp_path / "sub" / "replay.html"
    assert main(["export-html", str(planar), "-o", str(out), "--iterations", "0,last"]) == 0
    text = out.read_text()
    assert "window.ilcData" in text and '"initial": [0, 3]' in text
    assert "window.ilcLive = null" in text and "uPlot" in text
    printed = capsys.readouterr().out
    assert ("planar_joint: planar_2link, run, joint-space, traced frame 'ee'. 4 trials "
            "(stopped: max_iterations)") in printed
    assert f"wrote {out}" in printed


@pytest.mark.parametrize("args, message", [
    (["RUN", "--iterations", "0,9"], ("iteration 9 is out of range; this run has 4 finished "
                                      "trials: valid iterations are 0 to 3")),
    (["MISSING"], "does not exist"),
    (["RUN", "--frame", "tip"], "frame 'tip' not in robot 'planar_2link'"),
    (["RUN", "--speed", "0"], "--speed must be between 0.01 and 100"),
])
def test_bad_input_prints_one_paragraph_and_exits_2(planar, tmp_path, capsys, args,
                                                    message) -> None:
    args = [str(planar) if a == "RUN" else str(tmp_path / "x") if a == "MISSING" else a
            for a in args]
    for command in (["export-html", *args, "-o", str(tmp_path / "r.html")],
                    ["view", *args, "--port", "0"]):
        assert main(command) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and message in err and "Traceback" not in err


def test_the_commands_have_help_with_examples(capsys) -> None:
    for command in ("view", "export-html"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        assert "examples:" in capsys.readouterr().out
