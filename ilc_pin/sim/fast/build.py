"""Compile the fast paths (rollout.cpp, linearize.cpp) against the installed pin, once,
into a per-user cache.

Headers, libraries and compile definitions come from the files of the installed
distributions (libpinocchio or pin, cmeel-boost, cmeel-eigen), found with importlib.metadata;
nothing is hard-coded but the fallbacks below. The cache folder is keyed by a hash of the
source, pin's version, Python's version and the compile command, so upgrading any of them
rebuilds. Builds are atomic: compiled and self-checked in a temporary folder, then renamed.

Finding the toolchain scans the installed distributions' file lists (a quarter of a second),
so a successful build also writes a *stamp* beside it: keyed by what can be read without
that scan (the source, Python's and pin's versions, $CXX) and listing the files the module
depends on (itself, libpinocchio, boost.python) with their size and mtime. A later process
whose stamp still matches loads the module without looking for the toolchain.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import logging
import os
import sys
import sysconfig
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

from ilc_pin.errors import ResultsError
from ilc_pin.safe_fs import remove, write_bytes
from ilc_pin.cache import cache_root

log = logging.getLogger(__name__)

HERE = Path(__file__).parent


@dataclass(frozen=True)
class Extension:
    """One compiled module: `name` keys its cache folder, the module is `_<name>`; the
    first source is compiled, all of them (with headers) decide the build key."""

    name: str
    sources: tuple[str, ...]
    title: str = ""
    typical_seconds: float = 10.0  # measured on a quiet 2-core machine (g++ 12, -O2)

    @property
    def module(self) -> str:
        return f"_{self.name}"

    @property
    def source(self) -> Path:
        return HERE / self.sources[0]

    def digest(self) -> hashlib._Hash:
        h = hashlib.sha256()
        for name in self.sources:
            h.update((HERE / name).read_bytes())
        return h


#: The trial loop (`rollout.cpp`) and the norm-optimal update's loops (`linearize.cpp`).
ROLLOUT = Extension("rollout", ("rollout.cpp", "arrays.hpp"), "trial loop", 12)
LINEARIZE = Extension("linearize", ("linearize.cpp", "arrays.hpp"), "norm-optimal update", 23)
EXTENSIONS = (ROLLOUT, LINEARIZE)
SOURCE = ROLLOUT.source
MODULE = ROLLOUT.module
#: Seconds between two progress lines while the compiler runs.
PROGRESS_EVERY = 5.0
#: pinocchio_headers' definitions as of pin 3.x/4.x, used only if the CMake file is missing.
FALLBACK_DEFINES = (
    "BOOST_MPL_LIMIT_LIST_SIZE=30", "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
    "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "BOOST_FUSION_INVOKE_MAX_ARITY=12",
    "PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION",
)
#: CMake targets whose definitions the rollout inherits (it links pinocchio_default only).
CMAKE_TARGETS = ("pinocchio_headers", "pinocchio_default")


class BuildError(RuntimeError):
    """The fast rollout cannot be built here; the message says what is missing."""


@dataclass(frozen=True)
class Toolchain:
    """Everything the compile command needs."""

    cxx: str
    includes: tuple[str, ...]
    lib_dir: str
    libs: tuple[str, ...]
    defines: tuple[str, ...]

    def command(self, source: Path, output: Path) -> list[str]:
        # -ffp-contract=off: no fused multiply-add, so the arithmetic matches numpy's.
        return [self.cxx, "-O2", "-std=c++17", "-shared", "-fPIC", "-ffp-contract=off",
                "-DNDEBUG", *(f"-D{d}" for d in self.defines),
                *(f"-isystem{i}" for i in self.includes), str(source), "-o", str(output),
                f"-L{self.lib_dir}", f"-Wl,-rpath,{self.lib_dir}",
                *(f"-l{lib}" for lib in self.libs)]


def _locate(dists: tuple[str, ...], suffix: str) -> Path | None:
    """The first file of the first installed distribution whose path ends with suffix."""
    from importlib import metadata  # here: a warm start (stamped module) never needs it

    for dist in dists:
        try:
            files = metadata.files(dist) or []
        except metadata.PackageNotFoundError:
            continue
        for f in files:
            if str(f).endswith(suffix):
                return Path(str(f.locate())).resolve()
    return None


def _require(dists: tuple[str, ...], suffix: str, hint: str) -> Path:
    path = _locate(dists, suffix)
    if path is None:
        raise BuildError(f"{suffix} not found in the installed {' or '.join(dists)}; {hint}")
    return path


def _cmake_defines(targets_file: Path | None) -> tuple[str, ...]:
    """INTERFACE_COMPILE_DEFINITIONS of CMAKE_TARGETS, generator expressions dropped."""
    import re  # this and the build's other modules load only when building: start-up time

    if targets_file is None:
        log.debug("pinocchioTargets.cmake not found; using the known definitions")
        return FALLBACK_DEFINES
    text = targets_file.read_text()
    defines: list[str] = []
    for target in CMAKE_TARGETS:
        block = re.search(rf"set_target_properties\(pinocchio::{target} PROPERTIES(.*?)\n\)",
                          text, re.S)
        found = block and re.search(r'INTERFACE_COMPILE_DEFINITIONS "([^"]*)"', block.group(1))
        if found:
            defines += [d for d in found.group(1).split(";") if d and "$<" not in d]
    return tuple(dict.fromkeys(defines)) or FALLBACK_DEFINES


def find_toolchain() -> Toolchain:
    """Compiler, include and library folders, definitions; raises BuildError if incomplete."""
    import shutil

    cxx = shutil.which(os.environ.get("CXX", "g++"))
    if cxx is None:
        raise BuildError(f"no C++ compiler ({os.environ.get('CXX', 'g++')}) on PATH")
    pin_dists = ("libpinocchio", "pin")
    config = _require(pin_dists, "include/pinocchio/config.hpp", "reinstall pin")
    pin_lib = _require(pin_dists, "lib/libpinocchio_default.so", "reinstall pin")
    boost_python = f"boost_python{sys.version_info.major}{sys.version_info.minor}"
    boost = _require(("cmeel-boost",), "include/boost/python.hpp", "pip install cmeel-boost")
    _require(("cmeel-boost",), f"lib/lib{boost_python}.so", "pip install cmeel-boost")
    eigen = _locate(("cmeel-eigen",), "include/eigen3/Eigen/Core")
    if eigen is None and Path("/usr/include/eigen3/Eigen/Core").exists():
        eigen = Path("/usr/include/eigen3/Eigen/Core")
    if eigen is None:
        raise BuildError("Eigen headers not found; pip install cmeel-eigen")
    python_h = Path(sysconfig.get_paths()["include"]) / "Python.h"
    if not python_h.exists():
        raise BuildError(f"{python_h} not found; install Python's development headers")
    targets = _locate(pin_dists, "lib/cmake/pinocchio/pinocchioTargets.cmake")
    includes = dict.fromkeys(str(p) for p in (config.parents[1], boost.parents[1],
                                              eigen.parents[1], python_h.parent))
    return Toolchain(cxx, tuple(includes), str(pin_lib.parent), ("pinocchio_default",
                     boost_python), _cmake_defines(targets))


def _quick_key(ext: Extension = ROLLOUT) -> str:
    """Hash of what decides the build and is cheap to read: the sources, this file (the
    command), Python, pin's version, $CXX."""
    import pinocchio

    h = ext.digest()
    h.update(Path(__file__).read_bytes())  # the compile command is defined here
    for part in (sys.version, sys.executable, pinocchio.__version__, os.environ.get("CXX", "")):
        h.update(part.encode() + b"\0")
    return h.hexdigest()[:16]


def stamp_path(ext: Extension = ROLLOUT) -> Path:
    """The stamp of a successful build for the current source, Python, pin and $CXX."""
    return cache_root() / f"{ext.name}-{_quick_key(ext)}.stamp.json"


def _file_state(path: Path) -> list[int] | None:
    try:
        st = path.stat()
    except OSError:
        return None
    return [st.st_size, st.st_mtime_ns]


def _write_stamp(target: Path, toolchain: Toolchain, ext: Extension = ROLLOUT) -> None:
    """Record the built module and the libraries it links, with their size and mtime."""
    libs = [Path(toolchain.lib_dir) / f"lib{lib}.so" for lib in toolchain.libs]
    files = {str(p): _file_state(p) for p in (target, *libs) if p.exists()}
    stamp = stamp_path(ext)
    try:  # atomic, never through a link (safe_fs)
        write_bytes(stamp, json.dumps({"module": str(target), "files": files}).encode(),
                    cache_root(), fsync=False)
    except (OSError, ResultsError) as exc:  # a read-only cache still works, slower to start
        log.debug("cannot write %s: %s", stamp, exc)


def stamped_module(ext: Extension = ROLLOUT) -> Path | None:
    """The built module if its stamp matches (no file it lists changed), else None."""
    try:
        stamp = json.loads(stamp_path(ext).read_text())
        module, files = Path(stamp["module"]), stamp["files"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if str(module) not in files:
        return None
    if any(_file_state(Path(p)) != state for p, state in files.items()):
        return None
    return module


def build_key(toolchain: Toolchain, ext: Extension = ROLLOUT) -> str:
    """Hash of what the binary depends on: sources, pin and Python versions, command."""
    from importlib import metadata

    h = ext.digest()
    h.update(metadata.version("pin").encode())
    h.update(sys.version.encode())
    h.update(" ".join(toolchain.command(Path("src"), Path("out"))).encode())
    return h.hexdigest()[:16]


def module_path(toolchain: Toolchain, ext: Extension = ROLLOUT) -> Path:
    suffix = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
    return cache_root() / f"{ext.name}-{build_key(toolchain, ext)}" / f"{ext.module}{suffix}"


@dataclass(frozen=True)
class BuildReport:
    path: Path
    seconds: float
    max_rss_mb: float
    cached: bool


def build(force: bool = False, ext: Extension = ROLLOUT) -> BuildReport:
    """Compile and self-check the module unless a cached build exists; returns where.

    A failed build leaves a `.failed` note beside the cache folder, so later processes
    fall back at once instead of compiling again; force=True retries."""
    if not force:
        stamped = stamped_module(ext)
        if stamped is not None:
            return BuildReport(stamped, 0.0, 0.0, True)
    toolchain = find_toolchain()
    target = module_path(toolchain, ext)
    failed = target.parent.with_suffix(".failed")
    if target.exists() and not force:
        _write_stamp(target, toolchain, ext)
        return BuildReport(target, 0.0, 0.0, True)
    if failed.exists() and not force:
        raise BuildError(f"{failed.read_text()}\n(an earlier build failed; retry with "
                         f"`python -m ilc_pin.sim.fast --force`)")
    target.parent.parent.mkdir(parents=True, exist_ok=True)
    log.warning("compiling the fast %s once (about %.0f s on 2 cores) into %s",
                ext.title or ext.name, ext.typical_seconds, target.parent)
    try:
        report = _compile(toolchain, target, force, ext)
    except BuildError as exc:
        try:
            write_bytes(failed, str(exc).encode(), cache_root(), fsync=False)
        except (OSError, ResultsError) as note:
            log.debug("cannot write %s: %s", failed, note)
        raise
    failed.unlink(missing_ok=True)
    _write_stamp(target, toolchain, ext)
    log.info("built %s in %.1f s", target, report.seconds)
    return report


def _compile(toolchain: Toolchain, target: Path, force: bool,
             ext: Extension = ROLLOUT) -> BuildReport:
    """Compile into a temporary folder, self-check, then rename it into place."""
    import resource
    import shutil
    import tempfile
    import time

    tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=target.parent.parent))
    try:
        start = time.perf_counter()
        out = tmp / target.name
        returncode, stderr = _run_compiler(toolchain.command(ext.source, out), ext, start)
        seconds = time.perf_counter() - start
        if returncode != 0:
            raise BuildError(f"{toolchain.cxx} failed (exit {returncode}):\n{stderr[-4000:]}")
        rss_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        _self_check(out, ext)
        tmp.chmod(0o755)  # mkdtemp makes it private; a shared ILC_PIN_CACHE must be readable
        if force:
            remove(target.parent, cache_root())  # a link there goes itself, not its target
        try:
            tmp.rename(target.parent)
        except OSError:  # another process finished the same build first
            if not target.exists():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return BuildReport(target, seconds, rss_mb, False)


def _run_compiler(command: list[str], ext: Extension, start: float,
                  timeout: float = 900.0) -> tuple[int, str]:
    """Run the compiler, logging a progress line every PROGRESS_EVERY seconds (a build
    takes tens of seconds); (exit code, its standard error). The process is killed on
    timeout, by its pid."""
    import subprocess
    import time

    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    try:
        while True:
            try:
                _, stderr = proc.communicate(timeout=PROGRESS_EVERY)
                return proc.returncode, stderr
            except subprocess.TimeoutExpired:
                elapsed = time.perf_counter() - start
                if elapsed > timeout:
                    raise BuildError(f"{command[0]} took longer than {timeout:.0f} s") from None
                log.warning("  still compiling the %s: %.0f s (about %.0f s in all)",
                            ext.title or ext.name, elapsed, ext.typical_seconds)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _self_check(path: Path, ext: Extension = ROLLOUT) -> None:
    """Load the new module in a child process and compare it with pin's own functions: a
    define or alignment mismatch with pin's build would crash or disagree there, not here."""
    import subprocess

    try:
        proc = subprocess.run([sys.executable, str(HERE / "selfcheck.py"), str(path),
                               ext.name], capture_output=True, text=True, timeout=300)
    except subprocess.TimeoutExpired as exc:
        raise BuildError("the built module's self-check did not finish") from exc
    if proc.returncode != 0:
        raise BuildError(f"the built module failed its self-check (exit {proc.returncode}):\n"
                         f"{proc.stdout[-2000:]}{proc.stderr[-2000:]}")


def import_built(ext: Extension = ROLLOUT) -> ModuleType:
    """Build `ext` if needed (see `build`) and import it; BuildError if either fails."""
    try:
        path = build(ext=ext).path
        spec = importlib.util.spec_from_file_location(f"{__package__}.{ext.module}", path)
        if spec is None or spec.loader is None:
            raise ImportError(f"{path} is not an importable extension module")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    except (OSError, ImportError) as exc:
        raise BuildError(str(exc)) from exc
    return module
