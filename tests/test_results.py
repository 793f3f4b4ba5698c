"""Result folders you can trust: damaged, stray and foreign files are refused with one
paragraph (exit 2), leftovers go, resume rewrites nothing it need not, writers are atomic."""

from __future__ import annotations

import json
import logging
import os
import shutil
import subprocess
import sys
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import DATA, ROOT, paper_config, read_line
from ilc_pin.cli import main
from ilc_pin.config.sections import parse_config
from ilc_pin.errors import ConfigError, ResultsError
from ilc_pin.store.results import (load_run, read_trial, remove_leftovers, trial_path, write_json,
                                   write_trial)


def env():
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def cli(*args, cwd=None, timeout=120):
    return subprocess.run([sys.executable, "-m", "ilc_pin", *map(str, args)], cwd=cwd,
                          env=env(), capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def run_dir(made_run, tmp_path) -> Path:
    """A copy of the finished 4-trial planar_joint run (tests/data/planar_joint.yaml)."""
    out = tmp_path / "run"
    shutil.copytree(made_run("planar_joint"), out)
    return out


def one_paragraph(text: str) -> str:
    msg = text.strip()
    assert msg.startswith("error: ") and "\n" not in msg and "Traceback" not in msg, msg
    return msg


# ---- damaged trial files ---------------------------------------------------------------

def _rewrite(path: Path, **changes) -> None:
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    for k, v in changes.items():
        if v is None:
            del arrays[k]
        else:
            arrays[k] = v
    path.unlink()
    np.savez(path, **arrays)


def damage(kind: str, path: Path, made_run) -> None:
    """Damage the trial file at `path` in the way `kind` names."""
    data = path.read_bytes()
    if kind == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "garbage":
        path.write_bytes(os.urandom(4000))
    elif kind == "wrong keys":
        _rewrite(path, e=None)
    elif kind == "wrong shape":
        with np.load(path) as z:
            _rewrite(path, q=z["q"][:-5])
    elif kind == "index differs from name":
        with np.load(path) as z:
            _rewrite(path, index=np.int64(int(z["index"]) - 1))
    elif kind == "trial of another robot":  # planar 3-link, another N
        shutil.copy(trial_path(made_run("planar3_task"), 0), path)
        _rewrite(path, index=np.int64(int(path.stem.split("_")[1])))
    elif kind == "all NaN, not diverged":
        with np.load(path) as z:
            _rewrite(path, q=np.full_like(z["q"], np.nan), e=np.full_like(z["e"], np.nan))
    elif kind == "a folder":
        path.unlink()
        path.mkdir()
    elif kind == "a FIFO":
        path.unlink()
        os.mkfifo(path)
    else:
        raise AssertionError(kind)


KINDS = ["truncated", "empty", "garbage", "wrong keys", "wrong shape",
         "index differs from name", "trial of another robot", "all NaN, not diverged",
         "a folder"]


def test_a_plain_zip_error_is_what_numpy_raises_without_the_check(run_dir) -> None:
    """The errors the reader must catch are real: numpy raises BadZipFile and EOFError."""
    path = trial_path(run_dir, 3)
    damage("truncated", path, None)
    with pytest.raises((zipfile.BadZipFile, EOFError, ValueError, OSError)):
        with np.load(path) as z:
            z["q"]


@pytest.mark.parametrize("kind", KINDS)
def test_a_damaged_trial_file_is_one_paragraph_exit_2_in_plot_and_resume(
        run_dir, made_run, kind, capsys, tmp_path) -> None:
    path = trial_path(run_dir, 3)
    damage(kind, path, made_run)
    summary_before = (run_dir / "summary.json").read_bytes()
    with pytest.raises(ResultsError) as err:
        load_run(run_dir)
    assert "trial_0003.npz" in str(err.value) and "\n" not in str(err.value)

    assert main(["plot", str(run_dir), "--out", str(tmp_path / "figs")]) == 2
    assert "trial_0003.npz" in one_paragraph(capsys.readouterr().err)

    assert main(["run", str(DATA / "planar_joint.yaml"), "--out", str(run_dir), "--resume",
                 "--quiet"]) == 2
    assert "trial_0003.npz" in one_paragraph(capsys.readouterr().err)
    assert (run_dir / "summary.json").read_bytes() == summary_before  # not rewritten
    assert sorted(p.name for p in (run_dir / "trials").iterdir()) == [
        f"trial_{i:04d}.npz" for i in range(4)]


@pytest.mark.parametrize("kind", ["garbage", "a folder", "trial of another robot"])
def test_replay_readers_skip_a_damaged_trial_and_say_so(run_dir, made_run, kind, caplog,
                                                         capsys, tmp_path) -> None:
    damage(kind, trial_path(run_dir, 2), made_run)
    with caplog.at_level(logging.WARNING):
        run = load_run(run_dir, readable_only=True)
    assert len(run.trials) == 2 and "trial_0002.npz" in caplog.text
    assert main(["export-html", str(run_dir), "-o", str(tmp_path / "r.html")]) == 0
    assert (tmp_path / "r.html").stat().st_size > 10_000
    assert ". 2 trials (" in capsys.readouterr().out  # trials 0 and 1 on the page, 2 left out


def test_export_html_of_a_run_whose_first_trial_is_damaged_is_one_paragraph(
        run_dir, capsys, tmp_path) -> None:
    damage("truncated", trial_path(run_dir, 0), None)
    assert main(["export-html", str(run_dir), "-o", str(tmp_path / "r.html")]) == 2
    assert "no finished trial" in one_paragraph(capsys.readouterr().err)
    assert not (tmp_path / "r.html").exists()


def test_trial_files_written_by_np_savez_read_back_like_the_ones_written_now(run_dir
                                                                           ) -> None:
    """Folders written before trials were built in memory (np.savez streamed into the
    file) read, check and resume alike."""
    paths = sorted((run_dir / "trials").glob("trial_*.npz"))
    now = [read_trial(p) for p in paths]
    for p in paths:
        _rewrite(p)  # through np.savez, as the old writer did
    before = [read_trial(p) for p in paths]
    for a, b in zip(now, before):
        for name in ("t", "q", "v", "u_ff", "u_fb", "u", "y", "r", "e"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert (a.index, a.J, a.diverged, a.phase) == (b.index, b.J, b.diverged, b.phase)
        assert a.extra.keys() == b.extra.keys()
    assert [t.J for t in load_run(run_dir).trials] == [t.J for t in now]
    assert main(["run", str(run_dir / "config.yaml"), "--out", str(run_dir), "--resume",
                 "--quiet"]) == 0


def test_the_mark_of_a_measured_J_is_one_extra_member_and_files_without_it_still_load(
        run_dir) -> None:
    """A measured trial's J_relative_to is stored as one more member, beside the arrays
    and scalars older readers look for (and not an extra_ series, which they would check
    as one); a file without it (a simulated trial, or written before it existed) reads as
    None; a value that is not "motion" or "stamps" is a damaged file."""
    from ilc_pin.store.results import SCALARS, TRIAL_FIELDS

    path = trial_path(run_dir, 1)
    plain = read_trial(path)
    assert plain.J_relative_to is None
    with np.load(path) as z:
        assert "J_relative_to" not in z.files
    write_trial(run_dir, replace(plain, J_relative_to="motion"))
    with np.load(path) as z:
        members = set(z.files)
        assert str(z["J_relative_to"]) == "motion"
    assert members - set(TRIAL_FIELDS + SCALARS) - {k for k in members
                                                   if k.startswith("extra_")} == {"J_relative_to"}
    back = read_trial(path)
    assert back.J_relative_to == "motion" and back.J == plain.J
    _rewrite(path, J_relative_to=None)  # as a writer before the mark existed
    assert read_trial(path).J_relative_to is None
    _rewrite(path, J_relative_to=np.str_("guess"))
    with pytest.raises(ResultsError, match="J_relative_to is not one of motion, stamps"):
        read_trial(path)


def test_a_fifo_under_a_trials_name_is_never_opened(run_dir) -> None:
    damage("a FIFO", trial_path(run_dir, 3), None)
    for command in (["plot", run_dir], ["run", DATA / "planar_joint.yaml", "--out", run_dir,
                                        "--resume"]):
        result = cli(*command, timeout=60)  # opening the FIFO would block: a timeout here
        assert result.returncode == 2 and "a FIFO" in result.stderr, result.stderr
        assert "Traceback" not in result.stderr
    result = cli("export-html", run_dir, "-o", run_dir / "r.html", timeout=60)
    assert result.returncode == 0 and "a FIFO" in result.stderr


def test_a_summary_that_is_valid_json_but_not_an_object_is_one_paragraph(run_dir,
                                                                        capsys) -> None:
    (run_dir / "summary.json").write_text("[1, 2, 3]")
    assert main(["plot", str(run_dir)]) == 2
    assert "summary.json" in one_paragraph(capsys.readouterr().err)
    assert main(["run", str(DATA / "planar_joint.yaml"), "--out", str(run_dir), "--resume"]) == 2
    assert "summary.json" in one_paragraph(capsys.readouterr().err)
    assert len(load_run(run_dir, readable_only=True).trials) == 4


def test_a_stray_trial_after_a_gap_is_never_adopted(run_dir, capsys) -> None:
    trial = read_trial(trial_path(run_dir, 1))
    trial_path(run_dir, 3).unlink()
    write_trial(run_dir, replace(trial, index=6))  # valid in itself, but after a gap
    with pytest.raises(ResultsError, match="trial_0006.npz.*after a gap"):
        load_run(run_dir)
    assert main(["run", str(DATA / "planar_joint.yaml"), "--out", str(run_dir), "--resume",
                 "--quiet"]) == 2
    assert "trial_0006.npz" in one_paragraph(capsys.readouterr().err)
    assert not trial_path(run_dir, 3).exists()


def test_a_trial_of_another_config_of_the_same_robot_is_refused(run_dir, tmp_path,
                                                               write_config) -> None:
    data = yaml.safe_load((DATA / "planar_joint.yaml").read_text())
    data["reference"]["amplitude"] = 0.4
    other = tmp_path / "other"
    assert main(["run", str(write_config(data, "other.yaml")), "--out", str(other),
                 "--quiet"]) == 0
    shutil.copy(trial_path(other, 3), trial_path(run_dir, 3))
    with pytest.raises(ResultsError, match="trial_0003.npz.*reference r differs"):
        load_run(run_dir)


def test_resume_never_rewrites_a_finished_summary_from_trials_that_disagree(run_dir,
                                                                          capsys) -> None:
    summary = json.loads((run_dir / "summary.json").read_text())
    summary["J"][1] *= 2
    write_json(run_dir / "summary.json", summary)
    before = (run_dir / "summary.json").read_bytes()
    assert main(["run", str(DATA / "planar_joint.yaml"), "--out", str(run_dir), "--resume",
                 "--quiet"]) == 2
    assert "summary.json gives J" in one_paragraph(capsys.readouterr().err)
    assert (run_dir / "summary.json").read_bytes() == before


# ---- leftovers, resume that has nothing to do ---------------------------------------------

def test_resume_removes_leftover_temporaries_and_rewrites_nothing_when_done(run_dir) -> None:
    leftovers = [run_dir / ".summary.json.k3j2.json", run_dir / "trials" / ".trial_0004.npz.x.npz"]
    for p in leftovers:
        p.write_bytes(b"half a file")
    stat = (run_dir / "summary.json").stat()
    result = cli("run", DATA / "planar_joint.yaml", "--out", run_dir, "--resume")
    assert result.returncode == 0, result.stderr
    assert not any(p.exists() for p in leftovers)
    after = (run_dir / "summary.json").stat()
    assert (after.st_ino, after.st_mtime_ns) == (stat.st_ino, stat.st_mtime_ns)


def test_the_lock_owner_removes_leftovers_only_of_its_own_kind(tmp_path) -> None:
    keep = [tmp_path / "notes.txt", tmp_path / "summary.json"]
    gone = [tmp_path / ".summary.json.abc.json", tmp_path / ".config.yaml.q.yaml"]
    for p in keep + gone:
        p.write_text("x")
    assert sorted(remove_leftovers(tmp_path)) == sorted(gone)
    assert all(p.exists() for p in keep)


# ---- resume: what changed, where it goes on ------------------------------------------------

def test_resume_with_a_changed_config_names_the_keys_that_differ(tmp_path, write_config,
                                                                capsys) -> None:
    data = paper_config("ex1b_law2b", stop={"max_iterations": 2})
    out = tmp_path / "run"
    assert main(["run", str(write_config(data)), "--out", str(out), "--quiet"]) == 0
    data["time"] = {"dt": 0.005, "T": 1.0}
    data["feedback"]["Kp"] = [20.0, 10.0]
    assert main(["run", str(write_config(data)), "--out", str(out), "--resume"]) == 2
    msg = one_paragraph(capsys.readouterr().err)
    assert "time.T: 0.5 -> 1.0" in msg and "feedback.Kp: [10.0, 10.0] -> [20.0, 10.0]" in msg


def test_resume_says_at_which_trial_it_goes_on(tmp_path, write_config, capsys) -> None:
    data = paper_config("ex1b_law2b", stop={"max_iterations": 5})
    out = tmp_path / "run"
    assert main(["run", str(write_config(data)), "--out", str(out), "--quiet"]) == 0
    for i in (4, 5):
        trial_path(out, i).unlink()
    assert main(["run", str(write_config(data)), "--out", str(out), "--resume"]) == 0
    text = capsys.readouterr().out
    assert f"resuming {out} at trial 4 (4 finished trials kept)" in text
    assert "iter   4" in text and len(load_run(out).trials) == 6


@pytest.mark.parametrize("name", ["../../escaped", "/tmp/abs_escape", "", "a/b", "..", ".x"])
def test_a_config_name_cannot_place_results_outside_runs(tmp_path, write_config, name,
                                                         capsys) -> None:
    data = paper_config("ex1b_feedback_only")
    data["name"] = name
    with pytest.raises(ConfigError, match="letters, digits"):
        parse_config(data)
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    result = cli("run", write_config(data), cwd=work)
    assert result.returncode == 2 and "names the result folder" in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "config.yaml"]
    assert list(work.iterdir()) == [] and not Path("/tmp/abs_escape").exists()


# ---- --restart -----------------------------------------------------------------------------

def test_restart_starts_over_in_a_used_result_folder(tmp_path, write_config, capsys) -> None:
    out = tmp_path / "run"
    long = write_config(paper_config("ex1b_law2b", stop={"max_iterations": 6}), "long.yaml")
    short = write_config(paper_config("ex1b_law2b", stop={"max_iterations": 2}), "short.yaml")
    assert main(["run", str(long), "--out", str(out), "--quiet"]) == 0
    (out / "plots").mkdir()
    assert main(["run", str(short), "--out", str(out), "--quiet"]) == 2
    assert "--restart" in one_paragraph(capsys.readouterr().err)
    assert main(["run", str(short), "--out", str(out), "--restart"]) == 0
    run = load_run(out)
    assert len(run.trials) == 3 and run.config["stop"]["max_iterations"] == 2
    assert (out / "plots").is_dir()  # what the run did not write stays


def test_restart_refuses_a_folder_that_is_not_a_result_folder(tmp_path, capsys) -> None:
    folder = tmp_path / "home"
    (folder / "trials").mkdir(parents=True)
    (folder / "config.yaml").write_text("editor: vim\n")
    (folder / "trials" / "trial_0000.npz").write_text("mine")
    assert main(["run", str(DATA / "planar_joint.yaml"), "--out", str(folder),
                 "--restart"]) == 2
    assert "not an ilc-pin result folder" in one_paragraph(capsys.readouterr().err)
    assert (folder / "config.yaml").read_text() == "editor: vim\n"
    assert (folder / "trials" / "trial_0000.npz").read_text() == "mine"


def test_restart_refuses_a_trials_folder_with_files_ilc_pin_did_not_write(run_dir,
                                                                        capsys) -> None:
    (run_dir / "trials" / "notes.txt").write_text("keep")
    assert main(["run", str(DATA / "planar_joint.yaml"), "--out", str(run_dir),
                 "--restart"]) == 2
    assert "notes.txt" in one_paragraph(capsys.readouterr().err)
    assert len(load_run(run_dir).trials) == 4


def test_resume_and_restart_exclude_each_other(run_dir) -> None:
    result = cli("run", DATA / "planar_joint.yaml", "--out", run_dir, "--resume", "--restart")
    assert result.returncode == 2 and "not allowed with" in result.stderr


# ---- SIGTERM ---------------------------------------------------------------------------------

def terminate_after(args, prefix: str) -> tuple[subprocess.Popen, list[str], str]:
    """Start `ilc-pin ARGS`, send SIGTERM once it printed a line starting with prefix;
    returns the process, the lines it printed and its stderr."""
    proc = subprocess.Popen([sys.executable, "-m", "ilc_pin", *map(str, args)], env=env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    lines = []
    while line := read_line(proc.stdout, 120):
        lines.append(line)
        if line.startswith(prefix):
            break
    proc.terminate()
    rest, err = proc.communicate(timeout=60)
    return proc, lines + rest.splitlines(), err


def test_sigterm_during_a_run_ends_as_interrupted_and_resume_goes_on(tmp_path,
                                                                    write_config) -> None:
    data = paper_config("ex1b_feedback_only", time={"dt": 0.005, "T": 2.0},
                        stop={"tolerance": 1e-30, "max_iterations": 100_000})
    config, out = write_config(data), tmp_path / "run"
    proc, _, err = terminate_after(["run", config, "--out", out], "iter   2")
    assert proc.returncode == 143 and "terminated: every finished trial is kept" in err
    assert "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stop_reason"] == "interrupted"
    k = len(load_run(out).trials)
    assert k >= 3
    proc, lines, err = terminate_after(["run", config, "--out", out, "--resume"],
                                       f"iter {k + 1:3d}")
    assert proc.returncode == 143 and "Traceback" not in err
    assert f"resuming {out} at trial {k} ({k} finished trials kept)" in "".join(lines)
    assert len(load_run(out).trials) > k + 1
    assert json.loads((out / "summary.json").read_text())["stop_reason"] == "interrupted"


# ---- full and read-only disks ----------------------------------------------------------------

@pytest.fixture
def small_disk(tmp_path):
    """small_disk("128k"): a folder on a tmpfs of that size (mounted as root; skipped if
    this machine does not allow it). Unmounted afterwards."""
    mounts: list[Path] = []

    def make(size: str) -> Path:
        d = tmp_path / f"disk{len(mounts)}"
        d.mkdir()
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(d)],
                           capture_output=True, text=True)
        if r.returncode:
            pytest.skip(f"needs a small tmpfs (`mount -t tmpfs`, as root): {r.stderr.strip()}")
        mounts.append(d)
        return d
    yield make
    for d in reversed(mounts):
        subprocess.run(["umount", "-l", str(d)], capture_output=True)


def fill(disk: Path) -> None:
    """Fill the disk up to the last byte."""
    fd = os.open(disk / "filler", os.O_WRONLY | os.O_CREAT)
    try:
        while os.write(fd, b"\0" * 4096):
            pass
    except OSError:
        pass
    finally:
        os.close(fd)


def remount_read_only(disk: Path) -> None:
    r = subprocess.run(["mount", "-o", "remount,ro", str(disk)], capture_output=True, text=True)
    if r.returncode:
        pytest.skip(f"cannot remount read-only: {r.stderr.strip()}")


def error_line(stderr: str) -> str:
    assert "Traceback" not in stderr, stderr
    lines = [ln for ln in stderr.splitlines() if ln.startswith("error: ")]
    assert len(lines) == 1, stderr
    return lines[0]


def test_a_run_that_fills_the_disk_is_one_paragraph_and_leaves_a_readable_folder(
        small_disk) -> None:
    out = small_disk("128k") / "run"
    result = cli("run", ROOT / "configs" / "paper" / "ex1b_law2b.yaml", "--out", out)
    assert result.returncode == 2
    assert "the disk is full" in error_line(result.stderr)
    run = load_run(out)  # every file under a real name is whole; the summary agrees
    assert 0 < len(run.trials) < 28 and run.summary["stop_reason"] in ("interrupted", "running")
    assert not list(out.glob(".*.json*")) and not list((out / "trials").glob(".*"))
    result = cli("run", ROOT / "configs" / "paper" / "ex1b_law2b.yaml", "--out", out,
                 "--resume")
    assert result.returncode == 2 and "the disk is full" in error_line(result.stderr)
    assert len(load_run(out).trials) >= len(run.trials)


def test_plot_and_export_html_on_a_full_disk_keep_the_earlier_files(made_run,
                                                                    small_disk) -> None:
    disk = small_disk("4m")
    run = made_run("planar_joint")
    page = disk / "replay.html"
    assert cli("export-html", run, "-o", page).returncode == 0
    good = page.read_bytes()
    fill(disk)
    result = cli("export-html", run, "-o", page, "--iterations", "all")
    assert result.returncode == 2 and "the disk is full" in error_line(result.stderr)
    assert page.read_bytes() == good
    result = cli("plot", run, "--out", disk / "figs")
    assert result.returncode == 2 and "the disk is full" in error_line(result.stderr)
    assert not (disk / "figs" / "J.png").exists() and not list((disk / "figs").glob(".*"))


def test_a_read_only_result_folder_resumes_with_nothing_to_do_and_refuses_writes(
        made_run, small_disk) -> None:
    disk = small_disk("1m")
    run = disk / "run"
    shutil.copytree(made_run("planar_joint"), run)
    remount_read_only(disk)
    result = cli("run", DATA / "planar_joint.yaml", "--out", run, "--resume")
    assert result.returncode == 0, result.stderr  # nothing to do: nothing written
    assert result.stdout.splitlines()[-1].startswith("max_iterations after 3 iterations")
    for command in (["run", DATA / "planar_joint.yaml", "--out", disk / "new"],
                    ["plot", run], ["export-html", run]):
        result = cli(*command)
        assert result.returncode == 2, (command, result.stderr)
        assert "read-only" in error_line(result.stderr), command


# ---- size: the budget, and memory that does not grow ----------------------------------------

def test_a_run_too_big_for_the_budget_is_refused_before_it_starts(tmp_path,
                                                                 write_config) -> None:
    huge = write_config(paper_config("ex1b_law2b", time={"dt": 0.005, "T": 50_000.0}))
    result = cli("run", huge, "--out", tmp_path / "huge")
    assert result.returncode == 2 and not (tmp_path / "huge").exists()
    msg = error_line(result.stderr)
    assert "N = 10000000 samples" in msg and "MB of memory per trial" in msg
    assert "--max-memory MB" in msg and "--max-disk MB" in msg and "1840 MB of disk" in msg


def test_the_budget_can_be_raised(tmp_path, write_config, capsys) -> None:
    config = write_config(paper_config("ex1b_law2b", time={"dt": 0.005, "T": 10.0},
                                       stop={"max_iterations": 1}))
    assert main(["run", str(config), "--out", str(tmp_path / "a"), "--max-memory", "1"]) == 2
    assert "budget 1 MB" in one_paragraph(capsys.readouterr().err)
    assert main(["run", str(config), "--out", str(tmp_path / "a"), "--max-memory", "50",
                 "--quiet"]) == 0


@pytest.mark.parametrize("name", ["planar_joint", "planar3_task"])
def test_the_disk_estimate_is_the_size_of_a_real_trial_file(made_run, name) -> None:
    from ilc_pin.store.budget import estimate_for
    from ilc_pin.config.sections import load_config
    from ilc_pin.model.build import build_robot

    cfg = load_config(DATA / f"{name}.yaml")
    est = estimate_for(cfg, build_robot(cfg.robot))
    size = trial_path(made_run(name), 0).stat().st_size
    assert abs(est.trial_bytes - size) < 0.03 * size, (est.trial_bytes, size)


def test_the_loop_holds_at_most_two_trials_in_memory(tmp_path) -> None:
    import gc
    import weakref

    from ilc_pin.experiment import build_experiment

    cfg = parse_config(paper_config("ex1b_law1a_law2b"))
    seen: list[weakref.ref] = []
    alive: list[int] = []

    def count(p) -> None:
        seen.append(weakref.ref(p.trial))
        gc.collect()
        alive.append(sum(r() is not None for r in seen))
    build_experiment(cfg).loop.run(tmp_path, cfg.resolved(), on_trial=count)
    assert len(alive) > 5 and max(alive) <= 2, alive


def test_resuming_a_finished_run_says_so_and_leaves_every_file_unchanged(run_dir) -> None:
    def files():  # the lock file holds the pid of its last holder
        return {p: p.read_bytes() for p in run_dir.rglob("*") if p.is_file() and p.name != ".lock"}
    before = files()
    config = run_dir / "config.yaml"
    out = cli("run", str(config), "--out", str(run_dir), "--resume")
    assert out.returncode == 0, out.stderr
    assert f"nothing to resume: the run in {run_dir} has ended" in out.stdout
    assert not [line for line in out.stdout.splitlines()
                if line.startswith(("writing ", "resuming "))]
    assert files() == before


def test_a_refused_run_prints_no_writing_line_before_its_error(run_dir) -> None:
    out = cli("run", str(run_dir / "config.yaml"), "--out", str(run_dir))
    assert out.returncode == 2 and "already holds" in out.stderr
    assert not [line for line in out.stdout.splitlines() if line.startswith("writing ")]
