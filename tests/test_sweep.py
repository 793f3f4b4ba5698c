"""Sweeps: the file format (strict, errors naming the field), members made from a base
config, and runs on local processes and on real Dask clusters on 127.0.0.1 with the same
rows; a failing member does not stop the sweep; a killed coordinator loses nothing."""

from __future__ import annotations

import csv
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from conftest import PAPER, ROOT
from ilc_pin import ConfigError, load_run
from ilc_pin.sweep import Task, load_sweep, make_backend, parse_sweep, run_sweep
from ilc_pin.sweep.backends import SweepError
from ilc_pin.sweep.runner import SweepProgress, run_tasks

BASE = str(PAPER / "ex1b_law2b.yaml")
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def sweep_data(**changes):
    data = {"name": "grid", "base": BASE, "set": {"stop.max_iterations": 3},
            "parameters": [{"path": "feedback.Kv", "values": [[50.0, 50.0], [40.0, 40.0]]},
                           {"name": "plant", "samples": 2, "seed": 3, "random": {
                               "conditions.seed": {"integers": [0, 1000]}}}]}
    return data | changes


def grid(tmp_path, **changes):
    return parse_sweep(sweep_data(**changes), tmp_path, "grid.yaml")


def rows(out: Path) -> list[dict[str, str]]:
    with (out / "sweep.csv").open() as f:
        return list(csv.DictReader(f))


def results(out: Path) -> list[dict[str, str]]:
    """sweep.csv without the columns that may differ between runs (time, worker)."""
    return [{k: v for k, v in r.items() if k != "wall_time"} for r in rows(out)]


# ---- the file ---------------------------------------------------------------------

def test_entries_are_crossed_first_slowest_and_zips_go_together(tmp_path) -> None:
    sweep = grid(tmp_path, parameters=[
        {"path": "feedback.Kp", "values": [1.0, 2.0]},
        {"zip": [{"path": "stop.max_iterations", "values": [3, 4, 5]},
                 {"path": "time.T", "range": {"start": 0.5, "stop": 1.5, "num": 3}}]}])
    members = list(sweep.members())
    assert sweep.size == len(members) == 6
    assert [(m.columns["feedback.Kp"], m.columns["stop.max_iterations"], m.columns["time.T"])
            for m in members] == [(1.0, 3, 0.5), (1.0, 4, 1.0), (1.0, 5, 1.5),
                                  (2.0, 3, 0.5), (2.0, 4, 1.0), (2.0, 5, 1.5)]
    cfg = sweep.member_config(members[4])
    assert cfg.feedback.Kp == 2.0 and cfg.stop.max_iterations == 4 and cfg.time.T == 1.0
    assert "feedback.Kp=2.0" in cfg.overrides and cfg.name == "grid-m0004"


def test_a_log_range_goes_by_equal_ratios(tmp_path) -> None:
    sweep = grid(tmp_path, parameters=[{"path": "stop.tolerance", "range": {
        "start": 1e-6, "stop": 1e-3, "num": 4, "scale": "log"}}])
    values = [m.columns["stop.tolerance"] for m in sweep.members()]
    assert values == pytest.approx([1e-6, 1e-5, 1e-4, 1e-3], rel=1e-12)


def test_random_samples_are_seeded_and_more_samples_keep_the_first(tmp_path) -> None:
    def draws(samples, seed=3):
        sweep = grid(tmp_path, parameters=[{"name": "p", "samples": samples, "seed": seed,
                                            "random": {"stop.tolerance": {"uniform": [1, 2]},
                                                       "conditions.seed": {"integers": [0, 9]}}}])
        return [(m.columns["stop.tolerance"], m.columns["conditions.seed"])
                for m in sweep.members()]
    assert draws(3) == draws(3) and draws(5)[:3] == draws(3) and draws(3, 4) != draws(3)
    assert all(1 <= t < 2 and 0 <= s < 9 and isinstance(s, int) for t, s in draws(20))


def test_a_star_draws_a_value_for_every_entry_of_a_list(tmp_path) -> None:
    base = yaml.safe_load(Path(BASE).read_text())
    base["plant"] = {"robot": {"source": "planar_2link", "gravity": [0, 0, 0], "inertia": [
        {"link": "link1", "scale": 1.0}, {"link": "link2", "scale": 1.0}]}}
    sweep = parse_sweep({"config": base, "parameters": [{"name": "plant", "samples": 4, "random": {
        "plant.robot.inertia[*].scale": {"uniform": [0.8, 1.2]}}}]}, tmp_path, "mc.yaml")
    scales = [[i.scale for i in sweep.member_config(m).plant.robot.inertia]
              for m in sweep.members()]
    assert len(scales) == 4 and all(len(s) == 2 and 0.8 <= min(s) <= max(s) < 1.2
                                    for s in scales)
    assert len({x for s in scales for x in s}) == 8  # each link its own draw
    assert sweep.random_columns == ["plant", "plant.robot.inertia[0].scale",
                                    "plant.robot.inertia[1].scale"]


def test_derived_values_are_arithmetic_of_parameter_names(tmp_path) -> None:
    sweep = parse_sweep(yaml.safe_load((ROOT / "configs/sweeps/ex2a_gain_grid.yaml").read_text())
                        | {"base": str(PAPER / "ex2a_law2b.yaml")}, tmp_path, "g.yaml")
    pairs = [(u.Lv, u.Lp) for m in sweep.members()
             for u in [sweep.member_config(m).learning.updates[0]]]
    assert len(pairs) == 12 and (5.0, 50.0) in pairs and (40.0, 40.0) in pairs
    with pytest.raises(ConfigError, match="not an arithmetic expression"):
        grid(tmp_path, derived={"feedback.Kp": "__import__('os')"})
    with pytest.raises(ConfigError, match=r"unknown name\(s\) \['Kq'\]"):
        grid(tmp_path, parameters=[{"name": "Kv", "values": [1.0]}],
             derived={"feedback.Kp": "2 * Kq"})


@pytest.mark.parametrize("changes, expected", [
    ({"parameters": [{"path": "feedback.Kvv", "values": [1.0]}]},
     "'parameters[0].path': 'feedback.Kvv': unknown key 'Kvv' in 'feedback' (did you mean "
     "'Kv'?); the keys there are: type, Kp, Kv, Kd, Kn"),
    ({"parameters": [{"name": "p", "samples": 2,
                      "random": {"stop.tolerence": {"uniform": [1, 2]}}}]},
     "'parameters[0].random': 'stop.tolerence': unknown key 'tolerence' in 'stop'"),
    ({"set": {"learning.updates[2].L": 1}}, "'set': 'learning.updates[2].L': index [2] is "
                                            "out of range"),
    ({"parameters": [{"path": "feedback.Kp", "values": []}]},
     "'parameters[0].values' is empty: give at least one entry"),
    ({"parameters": []}, "'parameters' is empty"),
    ({"parameters": [{"path": "feedback.Kp", "range": {"start": 1, "stop": 2, "num": 0}}]},
     "'parameters[0].range.num': Input should be greater than 0"),
    ({"parameters": [{"path": "feedback.Kp", "values": [1.0], "valuez": [2]}]},
     "unknown key 'valuez' in 'parameters[0]'; allowed keys: name, path, values"),
    ({"paramters": []}, "unknown key 'paramters' in '(top level)'"),
    ({"parameters": [{"zip": [{"path": "feedback.Kp", "values": [1.0, 2.0]},
                              {"path": "feedback.Kv", "values": [1.0]}]}]},
     "zipped parameters must have equal lengths (feedback.Kp: 2, feedback.Kv: 1)"),
    ({"parameters": [{"path": "time.dt", "values": [0.005, "fast"]}]},
     "member 1 (time.dt=fast): invalid configuration:\n  - 'time.dt': Input should be a "
     "valid number"),
    ({"parameters": [{"name": "p", "samples": 2,
                      "random": {"stop.tolerance": {"uniform": [2, 1]}}}]},
     "uniform: expected [low, high] with low < high"),
])
def test_bad_sweeps_are_config_errors_naming_the_field(tmp_path, changes, expected) -> None:
    with pytest.raises(ConfigError) as info:
        sweep = grid(tmp_path, **changes)
        for m in sweep.members():
            sweep.member_config(m)
    assert expected in str(info.value)


# ---- running ----------------------------------------------------------------------

@pytest.mark.slow
def test_a_sweep_on_local_processes_writes_a_row_and_a_run_folder_per_member(tmp_path) -> None:
    sweep = grid(tmp_path)
    backend = make_backend("processes", 2)
    try:
        info = run_sweep(sweep, tmp_path / "out", backend)
    finally:
        backend.close()
    table = rows(tmp_path / "out")
    assert info["done"] == 4 and info["status"] == "finished" and len(table) == 4
    assert [r["member"] for r in table] == ["m0000", "m0001", "m0002", "m0003"]
    for r, m in zip(table, sweep.members()):
        run = load_run(tmp_path / "out" / "members" / r["member"])
        assert run.config["feedback"]["Kv"] == m.columns["feedback.Kv"]
        assert run.config["conditions"]["seed"] == m.columns["conditions.seed"]
        assert r["iterations"] == str(run.summary["iterations"]) == "3"
        assert float(r["final_J"]) == run.summary["J"][-1]
        assert float(r["best_J"]) == run.summary["best_J"] and r["status"] == "done"
        assert r["stop_reason"] == "max_iterations" and float(r["wall_time"]) > 0
    stored = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert stored["size"] == 4 and stored["columns"] == sweep.columns


@pytest.mark.slow
def test_failing_and_diverging_members_do_not_stop_the_sweep(tmp_path) -> None:
    sweep = grid(tmp_path, parameters=[{"path": "feedback.Kv", "values": [
        [50.0, 50.0], [1.0, 2.0, 3.0], [1.0e6, 1.0e6]]}])  # fine, wrong shape, unstable
    backend = make_backend("processes", 2)
    try:
        info = run_sweep(sweep, tmp_path / "out", backend)
    finally:
        backend.close()
    fine, bad, unstable = rows(tmp_path / "out")
    assert fine["status"] == "done" and fine["stop_reason"] == "max_iterations"
    assert bad["status"] == "failed" and "'feedback.Kv': expected" in bad["error"]
    assert unstable["status"] == "done" and unstable["stop_reason"] == "diverged"
    assert (info["done"], info["failed"]) == (2, 1)


def test_a_rerun_skips_finished_members_and_redoes_the_others(tmp_path) -> None:
    sweep, out = grid(tmp_path), tmp_path / "out"
    backend = make_backend("processes", 1)
    try:
        run_sweep(sweep, out, backend)
        first = results(out)
        (out / "members" / "m0002" / "member.json").unlink()  # as if killed while running
        stamp = (out / "members" / "m0001" / "member.json").stat().st_mtime_ns
        progress: list[SweepProgress] = []
        run_sweep(sweep, out, backend, on_progress=progress.append)
    finally:
        backend.close()
    assert results(out) == first
    assert (out / "members" / "m0001" / "member.json").stat().st_mtime_ns == stamp
    assert progress[-1].skipped == 3 and progress[-1].finished_now == 1


def test_an_out_folder_of_another_sweep_is_refused(tmp_path) -> None:
    backend = make_backend("processes", 1)
    try:
        run_sweep(grid(tmp_path, parameters=[{"path": "feedback.Kp", "values": [10.0]}]),
                  tmp_path / "out", backend)
        with pytest.raises(SweepError, match="holds a different sweep"):
            run_sweep(grid(tmp_path), tmp_path / "out", backend)
    finally:
        backend.close()


def test_tasks_are_submitted_in_a_bounded_window(tmp_path) -> None:
    class Counting:  # the real process pool, counting what is in flight
        def __init__(self) -> None:
            self.inner, self.most = make_backend("processes", 1), 0
            self.workers, self.local, self.live = 1, True, set()

        def submit(self, *args):
            future = self.inner.submit(*args)
            self.live = {f for f in self.live if not f.done()} | {future}
            self.most = max(self.most, len(self.live))
            return future

        def running(self, futures):
            return self.inner.running(futures)

    sweep = grid(tmp_path, parameters=[{"path": "stop.max_iterations", "values": [0] * 7}])
    counting = Counting()
    tasks = (Task(m.name, sweep.member_config(m).resolved(), tmp_path / m.name, m)
             for m in sweep.members())
    try:
        progress = SweepProgress(total=7)
        run_tasks(tasks, counting, progress, window=2)
    finally:
        counting.inner.close()
    assert progress.done == 7 and counting.most <= 2


# ---- Dask ---------------------------------------------------------------------------

@pytest.mark.slow
def test_a_local_dask_cluster_gives_the_same_table_as_local_processes(tmp_path) -> None:
    pytest.importorskip("distributed")
    sweep = grid(tmp_path)
    for name, kind in (("dask", "dask"), ("processes", "processes")):
        backend = make_backend(kind, 2)
        assert backend.workers == 2
        if kind == "dask":  # the scheduler, nannies and workers listen on loopback only
            addresses = listening_addresses(os.getpid())
            assert len(addresses) >= 5 and all(a.startswith("127.0.0.1:") for a in addresses)
        try:
            run_sweep(sweep, tmp_path / name, backend)
        finally:
            backend.close()
    assert results(tmp_path / "dask") == results(tmp_path / "processes")
    assert {r["status"] for r in rows(tmp_path / "dask")} == {"done"}
    assert "2 Dask workers" in json.loads((tmp_path / "dask" / "sweep.json").read_text())[
        "backend"]


def listening_addresses(root: int) -> list[str]:
    """ip:port of every listening TCP socket of process `root` and its descendants."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    pids, todo = set(), [root]
    while todo:
        pid = todo.pop()
        pids.add(pid)
        todo += children.get(pid, [])
    inodes = set()
    for pid in pids:
        for fd in Path(f"/proc/{pid}/fd").glob("*"):
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    out = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            cols = line.split()
            if cols[3] == "0A" and cols[9] in inodes:  # LISTEN
                ip, port = cols[1].split(":")
                shown = (socket.inet_ntoa(bytes.fromhex(ip)[::-1]) if len(ip) == 8 else ip)
                out.append(f"{shown}:{int(port, 16)}")
    return out


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


@pytest.mark.slow
def test_a_sweep_runs_on_a_separately_started_dask_cluster(tmp_path) -> None:
    pytest.importorskip("distributed")
    dask = Path(sys.executable).with_name("dask")
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    started = [subprocess.Popen([str(dask), "scheduler", "--host", "127.0.0.1", "--port",
                                 str(port), "--no-dashboard"], env=ENV, cwd=tmp_path,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        for _ in range(2):
            started.append(subprocess.Popen(
                [str(dask), "worker", address, "--nthreads", "1", "--host", "127.0.0.1",
                 "--no-dashboard", "--no-nanny"], env=ENV, cwd=tmp_path,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        deadline = time.time() + 60
        while True:  # both workers registered
            import distributed

            with distributed.Client(address, timeout=10) as client:
                if len(client.nthreads()) == 2:
                    break
            assert time.time() < deadline, "the two dask workers did not register"
            time.sleep(0.5)
        result = subprocess.run([sys.executable, "-m", "ilc_pin", "sweep", str(write(
            tmp_path, sweep_data())), "--out", str(tmp_path / "out"), "--scheduler", address],
            env=ENV, capture_output=True, text=True, timeout=300)
        assert result.returncode == 0, result.stderr
        assert f"2 Dask workers (scheduler {address})" in result.stdout
        workers = {json.loads((tmp_path / "out" / "members" / m / "member.json").read_text())[
            "worker"].split(":")[1] for m in ("m0000", "m0001", "m0002", "m0003")}
        assert workers <= {str(p.pid) for p in started[1:]} and len(workers) >= 1
        assert [r["status"] for r in rows(tmp_path / "out")] == ["done"] * 4
    finally:
        for proc in reversed(started):
            stop(proc)


def write(tmp_path: Path, data: dict) -> Path:
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.mark.slow
def test_an_unreachable_scheduler_is_a_clear_error_within_seconds(tmp_path) -> None:
    pytest.importorskip("distributed")
    from ilc_pin.sweep.backends import CONNECT_TIMEOUT

    address = f"tcp://127.0.0.1:{free_port()}"
    start = time.perf_counter()
    with pytest.raises(SweepError, match=f"cannot reach the Dask scheduler at {address}"):
        make_backend("dask", scheduler=address)
    assert time.perf_counter() - start < CONNECT_TIMEOUT + 5  # the connect timeout, no hang
    result = subprocess.run([sys.executable, "-m", "ilc_pin", "sweep", str(write(
        tmp_path, sweep_data())), "--out", str(tmp_path / "out"), "--scheduler", address],
        env=ENV, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:" in result.stderr
    assert "dask scheduler" in result.stderr and not (tmp_path / "out").exists()


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["processes", "dask"])
def test_a_killed_coordinator_loses_no_finished_member(tmp_path, backend) -> None:
    if backend == "dask":
        pytest.importorskip("distributed")
    data = sweep_data(set={"stop.max_iterations": 10, "stop.tolerance": 1e-12},
                      parameters=[{"path": "feedback.Kp", "values": [10.0 + i for i in range(6)]}])
    cmd = [sys.executable, "-m", "ilc_pin", "sweep", str(write(tmp_path, data)), "--out",
           str(tmp_path / "out"), "--workers", "2", "--backend", backend]
    coordinator = subprocess.Popen(cmd, env=ENV, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL)
    members = tmp_path / "out" / "members"
    try:
        deadline = time.time() + 120
        while len(list(members.glob("*/member.json"))) < 2:
            assert time.time() < deadline and coordinator.poll() is None
            time.sleep(0.05)
    finally:
        coordinator.send_signal(signal.SIGKILL)
        coordinator.wait(10)
    finished = {p.parent.name: p.read_text() for p in members.glob("*/member.json")}
    assert 2 <= len(finished) < 6
    time.sleep(1.5)  # the workers notice their coordinator is gone and stop
    again = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    table = rows(tmp_path / "out")
    assert [r["status"] for r in table] == ["done"] * 6
    for name, text in finished.items():  # kept, not run again
        assert (members / name / "member.json").read_text() == text
    assert all(r["iterations"] == "10" for r in table)


@pytest.mark.slow
def test_a_member_whose_folder_another_process_holds_fails_without_writing(tmp_path) -> None:
    from ilc_pin.store.lock import folder_lock

    sweep = grid(tmp_path, parameters=[{"path": "feedback.Kp", "values": [10.0]}])
    out, folder = tmp_path / "out", tmp_path / "out" / "members" / "m0000"
    backend = make_backend("processes", 1)
    try:
        run_sweep(sweep, out, backend)
        (folder / "member.json").unlink()  # unfinished, as after a kill
        before = sorted(p.stat().st_mtime_ns for p in folder.rglob("*.npz"))
        with folder_lock(folder):  # this process is "another writer"
            info = run_sweep(sweep, out, backend)
    finally:
        backend.close()
    (row,) = rows(out)
    assert info["failed"] == 1 and row["status"] == "failed" and "m0000" in row["error"]
    assert sorted(p.stat().st_mtime_ns for p in folder.rglob("*.npz")) == before


# ---- command line, progress, figures -----------------------------------------------

@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory) -> Path:
    """An 8-member sweep (Kp x Kv x 2 random plants) run through the CLI, piped."""
    tmp = tmp_path_factory.mktemp("sweep")
    data = sweep_data(set={"stop.max_iterations": 6, "stop.tolerance": 0.004}, parameters=[
        {"path": "feedback.Kp", "values": [10.0, 30.0]},
        {"path": "feedback.Kv", "values": [[50.0, 50.0], [5.0, 5.0]]},
        {"name": "plant", "samples": 2, "seed": 1, "random": {
            "conditions.noise.q_std": {"uniform": [0.0, 1.0e-3]}}}])
    result = subprocess.run([sys.executable, "-m", "ilc_pin", "sweep", str(write(tmp, data)),
                             "--out", str(tmp / "out"), "--workers", "2", "--backend",
                             "processes"], env=ENV, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    (tmp / "stdout.txt").write_text(result.stdout)
    return tmp / "out"


@pytest.mark.slow
def test_piped_output_has_one_line_per_member_and_no_bar(finished_sweep) -> None:
    out = (finished_sweep.parent / "stdout.txt").read_text()
    lines = out.splitlines()
    assert "\r" not in out and "ETA" not in out
    assert lines[0].startswith("sweep grid: 8 members on 2 local processes")
    members = sorted(ln.split(" ")[0] for ln in lines if ln.startswith("m00"))
    assert members == [f"m{i:04d}" for i in range(8)]
    assert "feedback.Kp=10.0, feedback.Kv=[50.0, 50.0], plant=0]" in out
    assert lines[-1].startswith("8 done (") and "0 failed of 8" in lines[-1]
    # a Monte Carlo sweep reports the fraction converged per setting of the others
    table = rows(finished_sweep)
    for kp in ("10.0", "30.0"):
        group = [r for r in table if r["feedback.Kp"] == kp and r["feedback.Kv"] == "[50.0, 50.0]"]
        n = sum(r["stop_reason"] == "converged" for r in group)
        assert f"feedback.Kp={kp}, feedback.Kv=[50.0, 50.0]: {n}/2 converged" in out


def test_the_bar_counts_done_failed_running_and_gives_an_eta() -> None:
    from ilc_pin.cli.sweep import bar

    p = SweepProgress(total=10, done=3, failed=1, running=2, elapsed=8.0, finished_now=4)
    assert bar(p, width=10) == "[####......] 3/10 done, 1 failed, 2 running, ETA 12s"
    assert bar(SweepProgress(total=4), width=4).endswith("ETA --")
    slow = SweepProgress(total=100, done=1, elapsed=65.0, finished_now=1)
    assert bar(slow).endswith("ETA 107m15s")


@pytest.mark.slow
def test_plot_of_a_sweep_folder_draws_heatmaps_curves_and_the_converged_fraction(
        finished_sweep, tmp_path) -> None:
    from ilc_pin.plots.sweep import _cell, heatmap_axes
    from ilc_pin.sweep.report import convergence_by_setting, load_sweep_result

    result = subprocess.run([sys.executable, "-m", "ilc_pin", "plot", str(finished_sweep),
                             "--out", str(tmp_path)], env=ENV, capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stderr
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    assert names == ["J_curves.png", "converged.png", "heatmap_J.png", "heatmap_iterations.png"]
    assert all(p.stat().st_size > 10_000 for p in tmp_path.glob("*.png"))
    loaded = load_sweep_result(finished_sweep)
    assert heatmap_axes(loaded) == ("feedback.Kp", "feedback.Kv")
    cell = [r for r in loaded.rows if r["feedback.Kp"] == "10.0" and r["feedback.Kv"] ==
            "[50.0, 50.0]"]
    converged = [int(r["iterations"]) for r in cell if r["stop_reason"] == "converged"]
    value, label = _cell(cell, "iterations")
    if converged:
        assert value == statistics.median(converged) and label.startswith(f"{value:g}")
    else:
        assert value != value and label  # NaN, labelled with how they stopped
    groups = convergence_by_setting(loaded)
    assert len(groups) == 4 and sum(g["members"] for g in groups) == 8


def test_bad_input_on_the_command_line_exits_2_with_one_paragraph(tmp_path, capsys) -> None:
    from ilc_pin.cli import main

    cases = {"empty grid": (sweep_data(parameters=[{"path": "feedback.Kp", "values": []}]),
                            "'parameters[0].values' is empty"),
             "unknown path": (sweep_data(set={"stop.tolerence": 1.0}),
                              "unknown key 'tolerence' in 'stop'"),
             "bad name": (sweep_data(name="../elsewhere"), "must be a plain folder name")}
    for what, (data, expected) in cases.items():
        assert main(["sweep", str(write(tmp_path, data)), "--out", str(tmp_path / "o")]) == 2

        err = capsys.readouterr().err
        assert expected in err and "Traceback" not in err, what
    assert not (tmp_path / "o").exists()
    assert main(["sweep", str(tmp_path / "missing.yaml")]) == 2
    assert "sweep file not found" in capsys.readouterr().err


@pytest.mark.slow
def test_without_dask_the_sweep_falls_back_to_local_processes(tmp_path) -> None:
    """As on a machine without the `dask` extra: importing distributed fails."""
    blocked = ("import sys; sys.modules['distributed'] = None; from ilc_pin.cli import main; "
               "sys.exit(main(sys.argv[1:]))")
    path = write(tmp_path, sweep_data(parameters=[{"path": "feedback.Kp", "values": [10.0]}]))
    result = subprocess.run([sys.executable, "-c", blocked, "sweep", str(path), "--out",
                             str(tmp_path / "out"), "--workers", "1"], env=ENV,
                            capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "on 1 local process," in result.stdout and rows(tmp_path / "out")[0]["status"] == "done"
    again = subprocess.run([sys.executable, "-c", blocked, "sweep", str(path), "--scheduler",
                            "tcp://127.0.0.1:1"], env=ENV, capture_output=True, text=True,
                           timeout=300, cwd=tmp_path)
    assert again.returncode == 2 and "needs Dask: pip install 'ilc_pin[dask]'" in again.stderr
