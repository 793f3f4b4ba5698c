"""The viewer serves only its user: loopback Host names only (no DNS rebinding), bad ports
and speeds are errors, a run name cannot break the page, and a mesh that cannot be loaded
is left out, named."""

from __future__ import annotations

import json
import logging
import re
import socket
from pathlib import Path

import pytest
import yaml
from conftest import edit_config

from ilc_pin.cli import main
from ilc_pin.viewer.bundle import FolderFeed
from ilc_pin.viewer.live import LiveServer, ViewerError

REPO = Path(__file__).resolve().parent.parent


def http_status(port: int, path: str, headers: dict[str, str]) -> int:
    """Status code of a raw HTTP/1.1 GET to 127.0.0.1:port with exactly these headers."""
    lines = [f"GET {path} HTTP/1.1"] + [f"{k}: {v}" for k, v in headers.items()]
    with socket.create_connection(("127.0.0.1", port), timeout=20) as s:
        s.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
        reply = s.recv(4096).decode(errors="replace")
    return int(reply.split()[1])


@pytest.fixture(scope="module")
def server(made_run):
    with LiveServer(FolderFeed(made_run("planar_joint")), port=0) as s:
        yield s


@pytest.mark.parametrize("host", ["127.0.0.1", "localhost", "[::1]"])
def test_the_page_is_served_to_loopback_host_names(server, host) -> None:
    assert http_status(server.port, "/", {"Host": f"{host}:{server.port}"}) == 200


def test_a_rebound_host_name_gets_neither_page_nor_trials(server) -> None:
    evil = {"Host": f"evil.example:{server.port}", "Origin": f"http://evil.example:{server.port}"}
    assert http_status(server.port, "/", evil) == 403
    assert http_status(server.port, "/poll?after=-1", evil) == 403


def test_a_loopback_page_of_another_origin_gets_no_trials(server) -> None:
    host = f"127.0.0.1:{server.port}"
    assert http_status(server.port, "/poll?after=-1&reason=null",
                       {"Host": host, "Origin": f"http://{host}"}) == 200
    assert http_status(server.port, "/poll?after=-1", {"Host": host,
                                                       "Origin": "http://evil.example"}) == 403


def test_a_bad_poll_is_a_400_and_an_unknown_path_a_404(server) -> None:
    host = {"Host": f"127.0.0.1:{server.port}"}
    assert http_status(server.port, "/poll?after=x", host) == 400
    assert http_status(server.port, "/static/../config.yaml", host) == 404


@pytest.mark.parametrize("port", ["-1", "70000", "http"])
def test_a_port_that_is_not_a_tcp_port_is_refused(planar, capsys, port) -> None:
    with pytest.raises(SystemExit) as info:
        main(["view", str(planar), "--port", port])
    assert info.value.code == 2 and "port" in capsys.readouterr().err


def test_the_server_refuses_a_port_outside_0_to_65535(planar) -> None:
    with pytest.raises(ViewerError, match="0..65535"):
        LiveServer(FolderFeed(planar), port=70000)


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
    assert "<!--" not in page and page.count("<script>") == 4
    data = re.search(r"window\.ilcData = (\{.*?\}); window\.ilcLive", page).group(1)
    assert json.loads(data)["run"] == name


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
