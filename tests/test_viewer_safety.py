"""The viewer serves only its user: loopback Host names only (no DNS rebinding), servers
started together each get their own ports, bad ports and speeds are errors, a run name
cannot break the exported page, and a mesh that cannot be loaded is left out, named."""

from __future__ import annotations

import json
import logging
import re
import socket
import threading
from pathlib import Path

import pytest
import yaml

from conftest import edit_config, free_port
from ilc_pin.cli import main
from ilc_pin.viewer import MeshcatServer
from ilc_pin.viewer.server import ViewerError

REPO = Path(__file__).resolve().parent.parent


def http_status(port: int, path: str, headers: dict[str, str]) -> int:
    """Status code of a raw HTTP/1.1 GET to 127.0.0.1:port with exactly these headers."""
    lines = [f"GET {path} HTTP/1.1"] + [f"{k}: {v}" for k, v in headers.items()]
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
        reply = s.recv(4096).decode(errors="replace")
    return int(reply.split()[1])


WEBSOCKET = {"Upgrade": "websocket", "Connection": "Upgrade", "Sec-WebSocket-Version": "13",
             "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ=="}


@pytest.fixture(scope="module")
def server():
    with MeshcatServer(free_port()) as s:
        yield s


@pytest.mark.parametrize("host", ["127.0.0.1", "localhost", "[::1]"])
def test_the_page_is_served_to_loopback_host_names(server, host) -> None:
    assert http_status(server.port, "/static/", {"Host": f"{host}:{server.port}"}) == 200


def test_a_rebound_host_name_gets_neither_page_nor_scene(server) -> None:
    evil = {"Host": f"evil.example:{server.port}", "Origin": f"http://evil.example:{server.port}"}
    assert http_status(server.port, "/static/", evil) == 403
    assert http_status(server.port, "/", {**evil, **WEBSOCKET}) == 403


def test_the_scene_socket_opens_for_a_loopback_page_only(server) -> None:
    host = f"127.0.0.1:{server.port}"
    assert http_status(server.port, "/", {"Host": host, "Origin": f"http://{host}",
                                          **WEBSOCKET}) == 101
    assert http_status(server.port, "/", {"Host": host, "Origin": "http://evil.example",
                                          **WEBSOCKET}) == 403


def test_three_viewers_started_at_once_all_start_on_their_own_ports() -> None:
    import zmq

    port = free_port()
    servers = [MeshcatServer(port) for _ in range(3)]
    errors: list[BaseException] = []

    def start(s: MeshcatServer) -> None:
        try:
            s.start()
        except BaseException as exc:  # noqa: BLE001 (collected for the assertion)
            errors.append(exc)

    threads = [threading.Thread(target=start, args=(s,)) for s in servers]
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join(60)
        assert not errors
        assert len({s.port for s in servers}) == 3 and len({s.zmq_url for s in servers}) == 3
        for s in servers:  # each ZMQ port belongs to its own server
            sock = zmq.Context.instance().socket(zmq.REQ)
            sock.setsockopt(zmq.LINGER, 0)
            sock.setsockopt(zmq.RCVTIMEO, 10000)
            sock.connect(s.zmq_url)
            sock.send(b"url")
            assert sock.recv().decode() == s.web_url
            sock.close()
    finally:
        for s in servers:
            s.stop()


@pytest.mark.parametrize("port", ["0", "-1", "70000"])
def test_a_port_that_is_not_a_tcp_port_is_refused(planar, capsys, port) -> None:
    with pytest.raises(SystemExit) as info:
        main(["view", str(planar), "--port", port])
    assert info.value.code == 2 and "1..65535" in capsys.readouterr().err


def test_the_server_refuses_port_0() -> None:
    with pytest.raises(ViewerError, match="1..65535"):
        MeshcatServer(0)


@pytest.mark.parametrize("speed", ["1e-300", "1e300"])
def test_an_absurd_speed_is_refused(planar, tmp_path, capsys, speed) -> None:
    assert main(["export-html", str(planar), "--speed", speed, "-o", str(tmp_path / "r.html")]) == 2
    assert "--speed must be between" in capsys.readouterr().err


def test_a_run_name_cannot_break_the_exported_page(planar, tmp_path) -> None:
    name = "<!--<script>x</script><b>&amp;\u2028"
    edit_config(planar, name=name)
    out = tmp_path / "r.html"
    assert main(["export-html", str(planar), "-o", str(out)]) == 0
    page = out.read_text()
    assert "<!--" not in page and page.count("<script>") == 2
    meta = re.search(r"var ilcReplay = (\{.*?\});\n", page).group(1)
    assert json.loads(meta)["run"] == name


def test_a_mesh_that_cannot_be_loaded_is_named_and_left_out(planar, tmp_path, caplog) -> None:
    text = (REPO / "robots" / "planar_2link.urdf").read_text()
    text = text.replace('<box size="1 0.05 0.05"/>', '<mesh filename="missing.stl"/>', 1)
    text = text.replace('<box size="1 0.05 0.05"/>',
                        '<mesh filename="http://example.com/arm.stl"/>', 1)
    urdf = tmp_path / "meshy.urdf"
    urdf.write_text(text)
    config = yaml.safe_load((planar / "config.yaml").read_text())
    edit_config(planar, robot={**config["robot"], "source": str(urdf)})
    out = tmp_path / "r.html"
    with caplog.at_level(logging.WARNING):
        assert main(["export-html", str(planar), "-o", str(out)]) == 0
    err = caplog.text
    assert "missing.stl" in err and "http://example.com/arm.stl" in err and out.is_file()
