"""What a command pays before its first trial: the parser imports almost nothing, the
compiled loop's cache is found without scanning installed file lists, and a URDF's
yourdfpy check runs once per file content."""

from __future__ import annotations

import os
import shutil
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

from ilc_pin.sim import fast
from ilc_pin.errors import RobotError
from ilc_pin.model.registry import ROBOTS_DIR
from ilc_pin.model.robot import load_robot, urdf_stamp, validate_urdf

ROOT = Path(__file__).resolve().parent.parent
build = importlib.import_module("ilc_pin.sim.fast.build")  # the module, not fast.build()
HEAVY = ("numpy", "pinocchio", "pydantic", "yaml", "scipy", "yourdfpy", "matplotlib", "meshcat")


def imported_after(code: str, env: dict[str, str] | None = None) -> set[str]:
    """Top-level modules a fresh interpreter has imported after running code."""
    probe = code + "\nimport sys\nprint(' '.join(sorted({m.split('.')[0] for m in sys.modules})))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True, cwd=ROOT, env={**os.environ, **(env or {})})
    return set(out.stdout.split())


def test_building_the_command_line_parser_imports_no_numerical_library() -> None:
    loaded = imported_after("from ilc_pin.cli import build_parser\nbuild_parser()")
    assert not loaded & set(HEAVY)


def test_import_ilc_pin_is_lazy_but_its_public_names_still_resolve() -> None:
    assert not imported_after("import ilc_pin") & set(HEAVY)
    import ilc_pin

    for name in ilc_pin.__all__:
        assert getattr(ilc_pin, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        ilc_pin.nope  # noqa: B018


@pytest.fixture
def cached_build(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A cache folder holding a copy of the built module, as a finished build leaves it."""
    if shutil.which(os.environ.get("CXX", "g++")) is None:
        pytest.skip("no C++ compiler (g++ or $CXX) on PATH: nothing is built here")
    real = fast.build().path
    monkeypatch.setenv("ILC_PIN_CACHE", str(tmp_path))
    target = build.module_path(build.find_toolchain())
    target.parent.mkdir(parents=True)
    shutil.copy2(real, target)
    return target


def test_a_stamped_build_is_found_without_looking_for_the_toolchain(
        cached_build: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert build.build().path == cached_build  # the full lookup, which writes the stamp
    assert build.stamped_module() == cached_build

    def no_scan() -> None:
        raise AssertionError("scanned the installed file lists")

    monkeypatch.setattr(build, "find_toolchain", no_scan)
    report = build.build()
    assert report.cached and report.path == cached_build


def test_a_changed_module_or_library_invalidates_the_stamp(cached_build: Path) -> None:
    build.build()
    os.utime(cached_build, ns=(0, 0))
    assert build.stamped_module() is None
    assert build.build().path == cached_build  # checked again the long way, stamped again
    assert build.stamped_module() == cached_build


def test_a_stamp_is_keyed_by_the_compiler(cached_build: Path, monkeypatch: pytest.MonkeyPatch
                                          ) -> None:
    build.build()
    monkeypatch.setenv("CXX", "clang++")
    assert build.stamped_module() is None


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("ILC_PIN_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_a_urdf_is_checked_once_per_content(cache: Path, tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    urdf = tmp_path / "arm.urdf"
    shutil.copy(ROBOTS_DIR / "planar_2link.urdf", urdf)
    checked: list[Path] = []
    from ilc_pin.model.robot import checker_digest

    checker_digest()  # of the real check (the stamp's key), before it is replaced here
    monkeypatch.setattr("ilc_pin.model.robot.check_urdf", checked.append)
    validate_urdf(urdf)
    validate_urdf(urdf)
    assert checked == [urdf] and urdf_stamp(urdf).is_file()
    urdf.write_text(urdf.read_text() + "<!-- edited -->\n")
    validate_urdf(urdf)
    assert checked == [urdf, urdf]


def test_an_invalid_urdf_is_reported_every_time(cache: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad.urdf"
    bad.write_text('<robot name="x"><link name="a"/><joint name="j" type="revolute">'
                   '</joint></robot>')
    for _ in range(2):
        with pytest.raises(RobotError, match="invalid URDF"):
            validate_urdf(bad)
    assert not urdf_stamp(bad).exists()


def test_loading_a_checked_urdf_does_not_import_yourdfpy(cache: Path) -> None:
    load_robot("planar_2link")  # checks it once, into the cache
    env = {"ILC_PIN_CACHE": str(cache)}
    assert "yourdfpy" not in imported_after(
        "from ilc_pin.model.robot import load_robot\nload_robot('planar_2link')", env)


@pytest.mark.parametrize("name", ["planar_2link", "planar_3link", "panda", "ur5"])
def test_link_inertias_read_by_the_standard_library_match_yourdfpy(name: str) -> None:
    import numpy as np
    import yourdfpy

    from ilc_pin.model.robot import link_inertias, resolve_urdf

    path = resolve_urdf(name)[0]
    ours = link_inertias(path)
    urdf = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False)
    theirs = {n: lk.inertial for n, lk in urdf.link_map.items() if lk.inertial is not None}
    assert sorted(ours) == sorted(theirs) and ours
    for link, inertial in theirs.items():
        origin = np.eye(4) if inertial.origin is None else np.asarray(inertial.origin)
        rot = origin[:3, :3]
        mass, inertia = ours[link]
        assert mass == float(inertial.mass)
        np.testing.assert_allclose(inertia.lever, origin[:3, 3], atol=1e-15)
        np.testing.assert_allclose(inertia.inertia, rot @ np.asarray(inertial.inertia) @ rot.T,
                                   atol=1e-12)


def test_inertia_overrides_do_not_import_yourdfpy(cache: Path) -> None:
    load_robot("panda")  # its URDF checked once, into the cache
    code = ("from ilc_pin.model.robot import InertiaOverride, load_robot\n"
            "load_robot('panda', inertia_overrides=[InertiaOverride('panda_link3', 1.2)])")
    assert "yourdfpy" not in imported_after(code, {"ILC_PIN_CACHE": str(cache)})


def test_a_run_imports_neither_importlib_metadata_nor_a_validation_library(
        tmp_path: Path) -> None:
    """importlib.metadata (with the email parser behind it) and a schema library's
    validators cost a third of a short run's start-up; a warm run needs neither."""
    def run(out: str) -> set[str]:
        return imported_after(f"from ilc_pin.learn import run_config\n"
                              f"run_config({str(ROOT / 'configs/paper/ex1b_law2b.yaml')!r}, "
                              f"{str(tmp_path / out)!r})")

    run("first")  # builds what is not built yet, fills the URDF check's cache
    loaded = run("second")
    assert "ilc_pin" in loaded and "pinocchio" in loaded  # it did run
    assert "pydantic" not in loaded and "email" not in loaded


def test_the_program_freezes_what_is_left_before_the_interpreter_exits() -> None:
    """`python -m ilc_pin` and the console script end through cli.entry: main's exit code,
    then gc.freeze, so the collections at exit skip every module's objects."""
    assert 'ilc-pin = "ilc_pin.cli:entry"' in (ROOT / "pyproject.toml").read_text()
    assert "entry()" in (ROOT / "ilc_pin" / "__main__.py").read_text()
    probe = ("import gc, sys\nfrom ilc_pin.cli import entry\n"
             "sys.argv = ['ilc-pin', '--debug']\ncode = entry()\n"
             "print(code, gc.get_freeze_count() > 0, gc.get_threshold()[0])")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    code, frozen, threshold = out.stdout.split()[-3:]
    assert code == "2" and frozen == "True"  # no command: the help and exit code 2
    assert int(threshold) > 700  # fewer collections than Python's default


@pytest.mark.parametrize("change", [{}, {"measurement": {"lowpass_hz": 20.0}},
                                    {"time": {"dt": 0.004, "T": 0.5}}],
                         ids=["plain", "low-pass", "decimated"])
def test_a_step_with_a_measured_log_imports_no_scipy(tmp_path: Path, change: dict) -> None:
    """scipy.interpolate and scipy.signal took 0.6 s of the robot user's wait between two
    trials; the alignment needs neither, also when it filters (measurement.lowpass_hz, or
    the anti-aliasing low-pass when the 500 Hz log is read on a 250 Hz grid)."""
    import json

    import yaml

    from ilc_pin.cli import main
    from ilc_pin.io.logwriters import write_log
    from robot_loop import Robot

    data = yaml.safe_load((ROOT / "configs/robot/ur5_position_circle.yaml").read_text())
    data["time"] = {"dt": 0.001, "T": 0.5}
    data.update(change)
    config, session = tmp_path / "ur5.yaml", tmp_path / "session"
    config.write_text(yaml.safe_dump(data, sort_keys=False))
    assert main(["step", str(config), "--session", str(session)]) == 0
    _, recorded = Robot(data).play(session / "command.npz")
    log = write_log(tmp_path / "trial0.csv", recorded)
    argv = ["step", str(config), "--session", str(session), "--measured", str(log)]
    loaded = imported_after("import contextlib, io\nfrom ilc_pin.cli import main\n"
                            f"with contextlib.redirect_stdout(io.StringIO()):\n"
                            f"    assert main({argv!r}) == 0")
    assert "ilc_pin" in loaded and "pinocchio" in loaded  # it did run
    assert "scipy" not in loaded
    alignment = json.loads((session / "session.json").read_text())["trials"][0]["alignment"]
    filtered = alignment["lowpass_hz"] or alignment["antialias_hz"]
    assert (filtered is not None) == bool(change)  # the filtered path was taken
