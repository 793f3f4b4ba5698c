"""Results on disk: every finished trial is written atomically as it completes.

Layout of a result folder:

    DIR/config.yaml            the resolved configuration (all defaults filled in)
    DIR/summary.json           {"iterations", "J", "stop_reason", "converged", ...}
    DIR/trials/trial_0000.npz  one file per trial (NumPy .npz), arrays:
        t (N+1,) [s], q (N+1, nq), v (N+1, nv), u_ff, u_fb, u (N, nv),
        y, r, e (N+1, 2m), J (), diverged (), phase (), index (), extra_<name>
        per-sample series, and for a measured trial J_relative_to () ("motion": its J is
        relative to a start found from the motion; "stamps"; absent in a simulated trial
        and in files written before it existed, which readers skip), and for a probe trial
        of model-free ILC purpose () ("probe"; absent: "learning")
    DIR/.lock                  the writer's lock (`lock.folder_lock`)

`summary.json` is rewritten after every trial ("stop_reason": "running" until the run ends,
"interrupted" if it was stopped), so a folder is always readable. `load_run` reads it back
and checks every file: a damaged, foreign or stray trial file is a `ResultsError` that
names the file and says what to do (or, with readable_only, is skipped with a warning).

Every writer goes through a temporary file in the same folder (`.NAME.XXXX`), fsync and
rename, so a crash, a full disk or a kill never leaves a half-written file under a real
name; leftover temporaries are removed by the next writer (`remove_leftovers`).
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
import yaml

from ilc_pin import safe_fs
from ilc_pin.safe_fs import write_failure
from ilc_pin.errors import ResultsError
from ilc_pin.store.npz import npz_bytes
from ilc_pin.config.safe_yaml import dump_yaml
from ilc_pin.trial import J_RELATIVE_TO, PURPOSES, Trial
from ilc_pin.store.writer import Writer

log = logging.getLogger(__name__)

TRIAL_FIELDS = ("t", "q", "v", "u_ff", "u_fb", "u", "y", "r", "e")
SCALARS = ("J", "diverged", "phase", "index")
TRIAL_NAME = re.compile(r"trial_(\d{4,})\.npz")
#: Temporary files of `_atomic_write` (glob patterns, relative to the result folder).
LEFTOVERS = (".summary.json.*", ".config.yaml.*", "trials/.trial_*.npz.*")
#: yaml.safe_load's loader, on libyaml when PyYAML has it.
SAFE_LOADER = yaml.CSafeLoader if yaml.__with_libyaml__ else yaml.SafeLoader
#: stop_reason of a run that has not ended: a trial may be on disk before the summary.
UNFINISHED = ("running", "interrupted")


# ---- writing ---------------------------------------------------------------------------

def atomic_write(path: str | Path, write: Callable[[Any], Any], suffix: str = "",
                 writer: Writer | None = None, root: str | Path | None = None) -> Path:
    """Write through a temporary file in the same folder (fsync), then rename over `path`:
    readers see the old file or the whole new one, never a part. With a `Writer`, the
    fsync and rename happen in its background threads. An OSError (disk full, read-only
    folder) is a `ResultsError`; the temporary file is removed. Never through a link: a
    link at `path`, or among its folders below `root` (default: its own folder, e.g. the
    result folder for DIR/trials/trial_0000.npz), is a `ResultsError` (`safe_fs`)."""
    path = Path(path)
    root = None if root is None else Path(root)
    if writer is not None:
        try:
            writer.write(path, write, suffix, root)
        except OSError as exc:
            raise ResultsError(write_failure(path, exc)) from exc
        return path
    tmp: str | None = None
    try:
        fd, tmp = safe_fs.temporary_beside(path, suffix, root)
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        tmp = None
    except OSError as exc:
        raise ResultsError(write_failure(path, exc)) from exc
    finally:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
    return path


_atomic_write = atomic_write  # the name used before it was public


def trial_path(directory: Path, index: int) -> Path:
    return Path(directory) / "trials" / f"trial_{index:04d}.npz"


def write_trial(directory: Path, trial: Trial, writer: Writer | None = None) -> Path:
    """Atomically write one trial record; returns its path. The archive is built in memory
    (`npz.npz_bytes`: the arrays np.savez would store) and written in one piece."""
    arrays = {name: getattr(trial, name) for name in TRIAL_FIELDS}
    arrays |= {f"extra_{k}": v for k, v in trial.extra.items()}
    arrays |= {"J": np.float64(trial.J), "diverged": np.bool_(trial.diverged),
               "phase": np.str_(trial.phase), "index": np.int64(trial.index)}
    if trial.J_relative_to is not None:  # a member older readers do not look for
        arrays["J_relative_to"] = np.str_(trial.J_relative_to)
    if trial.purpose != "learning":  # learning trials stay as before (older readers)
        arrays["purpose"] = np.str_(trial.purpose)
    data = npz_bytes(arrays)
    return atomic_write(trial_path(directory, trial.index), lambda f: f.write(data), ".npz",
                        writer, directory)


def write_json(path: Path, data: dict[str, Any], writer: Writer | None = None) -> None:
    text = json.dumps(data, indent=2, allow_nan=False).encode()
    atomic_write(path, lambda f: f.write(text), ".json", writer)


def write_config(directory: Path, config: dict[str, Any], writer: Writer | None = None) -> None:
    text = dump_yaml(config).encode()
    atomic_write(Path(directory) / "config.yaml", lambda f: f.write(text), ".yaml", writer)


def finite_or_none(x: float) -> float | None:
    """JSON has no NaN/inf: a diverged trial's J is written as null."""
    return float(x) if math.isfinite(x) else None


def remove_leftovers(directory: Path) -> list[Path]:
    """Delete the temporary files a killed writer left in a result folder; returns them.
    Only the folder's writer (the holder of its lock) may call this."""
    directory = Path(directory)
    # glob would walk through a link at DIR/trials: such a folder is refused, not entered
    safe_fs.folders(directory, directory / "trials", create=False, action="clean up")
    found = [p for pattern in LEFTOVERS for p in directory.glob(pattern)
             if p.is_symlink() or p.is_file()]
    for p in found:
        try:
            safe_fs.remove(p, directory)  # a link is removed itself, never what it points to
        except FileNotFoundError:
            pass
        except OSError as exc:
            raise ResultsError(f"cannot remove the leftover temporary file {p}: "
                               f"{exc.strerror}; remove it by hand") from exc
    if found:
        log.info("removed %d leftover temporary files in %s", len(found), directory)
    return found


def clear_run(directory: Path) -> int:
    """Delete the earlier run in `directory` (for `ilc-pin run --restart`): its trial files,
    summary.json, config.yaml and temporaries; returns how many files went. Refuses
    (`ResultsError`, nothing deleted) unless the folder is an ilc-pin result folder: its
    config.yaml an ilc-pin config, trials/ holding nothing but trial files. Other files
    (plots/, replay.html, your notes) stay. Call it holding the folder's lock."""
    d = Path(directory)
    trials = d / "trials"
    if not (d / "config.yaml").exists() and not trials.exists():
        return 0  # nothing of a run here: a new or an unrelated folder stays as it is
    refuse = f"refusing to --restart in {d}: "
    config = read_config(d) if (d / "config.yaml").exists() else None
    if config is None or not {"robot", "time", "reference"} <= set(config):
        raise ResultsError(refuse + "it is not an ilc-pin result folder (its config.yaml is "
                           "missing or not an ilc-pin config); delete its contents yourself "
                           "or choose another --out folder")
    files = []
    if safe_fs.is_link(trials):
        raise safe_fs.link_error(trials, "--restart in", d)
    if trials.exists():
        if not trials.is_dir():
            raise ResultsError(refuse + f"{trials} is not a folder; remove it yourself")
        for p in trials.iterdir():
            ours = TRIAL_NAME.fullmatch(p.name) or p.match(".trial_*.npz.*")
            if not ours or (p.is_dir() and not p.is_symlink()):
                raise ResultsError(refuse + f"{p} was not written by ilc-pin; remove it "
                                   "yourself or choose another --out folder")
            files.append(p)
    files += [p for p in (d / "summary.json", d / "config.yaml") if os.path.lexists(p)]
    files += [p for pattern in LEFTOVERS[:2] for p in d.glob(pattern)]
    try:
        for p in files:
            os.unlink(p)  # a file, or a link itself: never what a link points to
        if trials.exists():
            trials.rmdir()
    except OSError as exc:
        raise ResultsError(f"cannot delete the earlier run in {d}: {exc.strerror} "
                           f"({exc.filename}); make the folder writable or choose another "
                           "--out folder") from exc
    log.info("removed %d files of the earlier run in %s", len(files), d)
    return len(files)


# ---- the files of a folder -------------------------------------------------------------

def trial_files(directory: Path) -> dict[int, Path]:
    """Every entry of DIR/trials named like a trial file (of any kind), by index."""
    folder = Path(directory) / "trials"
    if not folder.is_dir():
        return {}
    found = {}
    for p in folder.iterdir():
        m = TRIAL_NAME.fullmatch(p.name)
        if m:
            found[int(m.group(1))] = p
    return dict(sorted(found.items()))


def list_trials(directory: Path) -> list[Path]:
    """Trial files in index order; stops at the first gap (see `stray_trials`)."""
    files = trial_files(directory)
    paths = []
    while len(paths) in files:
        paths.append(files[len(paths)])
    return paths


def stray_trials(directory: Path) -> list[Path]:
    """Trial files after the first gap in the numbering: no run wrote them in order."""
    files = trial_files(directory)
    n = len(list_trials(directory))
    return [p for i, p in files.items() if i > n]


# ---- reading and checking one trial ----------------------------------------------------

@dataclass(frozen=True)
class TrialShape:
    """What the trials of one run must have in common: N samples, nq, nv, ny = 2 m
    columns of y, r, e (None: not known). `t` and `r`: the run's time grid and reference,
    equal in every trial of it."""

    N: int | None = None
    nq: int | None = None
    nv: int | None = None
    ny: int | None = None
    t: np.ndarray | None = None
    r: np.ndarray | None = None

    @classmethod
    def of(cls, trial: Trial) -> "TrialShape":
        return cls(trial.N, trial.q.shape[1], trial.v.shape[1], trial.e.shape[1],
                   trial.t, trial.r)

    def merged(self, other: "TrialShape") -> "TrialShape":
        """Known values of self, the rest from other."""
        pick = {k: getattr(self, k) if getattr(self, k) is not None else getattr(other, k)
                for k in ("N", "nq", "nv", "ny", "t", "r")}
        return TrialShape(**pick)

    def mismatch(self, trial: Trial, source: str) -> str | None:
        """Why `trial` cannot belong to a run of this shape, or None."""
        got = TrialShape.of(trial)
        for key, what in (("N", "samples"), ("nq", "joint positions (nq)"),
                          ("nv", "joint velocities (nv)"), ("ny", "output columns")):
            want, have = getattr(self, key), getattr(got, key)
            if want is not None and want != have:
                return f"it has {have} {what} where {source} has {want}"
        if self.t is not None and not np.allclose(trial.t, self.t, rtol=1e-12, atol=1e-12):
            return f"its time grid differs from that of {source}"
        if self.r is not None and not np.allclose(trial.r, self.r, rtol=1e-9, atol=1e-12):
            return f"its reference r differs from that of {source}"
        return None


def damaged(path: Path, what: str) -> ResultsError:
    return ResultsError(
        f"trial file {path} cannot be used: {what}. It is damaged (a crash or a full disk "
        "while copying), or it belongs to another run. Delete it and the trial files after "
        "it to keep the trials before it (then `ilc-pin run CONFIG --out DIR --resume` "
        "continues from there), or start over with `--restart`")


def read_trial(path: Path, index: int | None = None, shape: TrialShape | None = None,
               source: str = "this run") -> Trial:
    """Read and check one trial file written by `write_trial`.

    index: the index its file name says (default: parsed from the name); shape: what the
    run's trials must have (a trial of another robot or task is refused). Any damage is a
    `ResultsError` naming the file: not a regular file (a folder, a FIFO: never opened),
    not a .npz archive, missing arrays, inconsistent shapes, a wrong stored index,
    non-finite data in a trial not marked diverged.
    """
    path = Path(path)
    if index is None:
        m = TRIAL_NAME.fullmatch(path.name)
        index = int(m.group(1)) if m else None
    try:
        mode = os.stat(path).st_mode
    except OSError as exc:
        raise damaged(path, f"it cannot be opened ({exc.strerror})") from exc
    if not stat.S_ISREG(mode):
        kind = ("a folder" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode)
                else "not a regular file")
        raise damaged(path, f"it is {kind}, not a trial file")
    trial = _load(path)
    problem = _inconsistency(trial, index)
    if problem is None and shape is not None:
        problem = shape.mismatch(trial, source)
    if problem is not None:
        raise damaged(path, problem)
    return trial


def _load(path: Path) -> Trial:
    try:
        with np.load(path, allow_pickle=False) as z:
            if not hasattr(z, "files"):
                raise ValueError("it holds a single array, not a trial archive")
            missing = [k for k in TRIAL_FIELDS + SCALARS if k not in z.files]
            if missing:
                raise ValueError(f"it lacks the arrays {', '.join(missing)}")
            fields = [z[name] for name in TRIAL_FIELDS]
            bad = [n for n, a in zip(TRIAL_FIELDS, fields) if a.dtype.kind not in "fiu"]
            if bad:
                raise ValueError(f"its arrays {', '.join(bad)} are not numbers")
            extra = {k[len("extra_"):]: z[k] for k in z.files if k.startswith("extra_")}
            scalars = {k: z[k] for k in SCALARS}
            mark = z["J_relative_to"] if "J_relative_to" in z.files else None
            purpose = z["purpose"] if "purpose" in z.files else np.str_("learning")
    except ValueError as exc:
        raise damaged(path, str(exc)) from exc
    # np.load of a damaged file raises whatever its decoders meet (BadZipFile, EOFError,
    # zlib.error, OSError, UnicodeDecodeError, ...): all of them mean "damaged".
    except Exception as exc:  # noqa: BLE001
        raise damaged(path, f"it is not a readable .npz archive ({type(exc).__name__}: "
                      f"{exc})") from exc
    if any(a.shape != () for a in scalars.values()) or scalars["phase"].dtype.kind != "U" \
            or scalars["index"].dtype.kind not in "iu" or scalars["J"].dtype.kind != "f":
        raise damaged(path, "its J, diverged, phase or index is not a single value of the "
                      "right type")
    if mark is not None and (mark.shape != () or mark.dtype.kind != "U"
                             or str(mark) not in J_RELATIVE_TO):
        raise damaged(path, f"its J_relative_to is not one of {', '.join(J_RELATIVE_TO)}")
    if purpose.shape != () or purpose.dtype.kind != "U" or str(purpose) not in PURPOSES:
        raise damaged(path, f"its purpose is not one of {', '.join(PURPOSES)}")
    return Trial(int(scalars["index"]), *(np.asarray(a, float) for a in fields),
                 J=float(scalars["J"]), diverged=bool(scalars["diverged"]), extra=extra,
                 phase=str(scalars["phase"]), J_relative_to=None if mark is None else str(mark),
                 purpose=str(purpose))


def _inconsistency(t: Trial, index: int | None) -> str | None:
    """Why a trial record is not one a trial runner could have produced, or None."""
    if index is not None and t.index != index:
        return f"it says it is trial {t.index}, but its file name says trial {index}"
    if t.t.ndim != 1 or len(t.t) < 2:
        return f"its time grid t has shape {t.t.shape}, not (N+1,)"
    N1 = len(t.t)
    want = {"q": (N1, None), "v": (N1, None), "u_ff": (N1 - 1, None),
            "u_fb": (N1 - 1, None), "u": (N1 - 1, None), "y": (N1, None), "r": (N1, None),
            "e": (N1, None)}
    for name, (rows, _) in want.items():
        a = getattr(t, name)
        if a.ndim != 2 or a.shape[0] != rows or a.shape[1] == 0:
            return f"its array {name} has shape {a.shape}, expected ({rows}, n) for N = {N1 - 1}"
    nv, ny = t.v.shape[1], t.e.shape[1]
    if any(getattr(t, n).shape[1] != nv for n in ("u_ff", "u_fb", "u")):
        return f"its inputs do not have nv = {nv} columns like v"
    if t.y.shape[1] != ny or t.r.shape[1] != ny or ny % 2:
        return "its y, r and e do not have the same even number of columns"
    for name, a in t.extra.items():
        if a.ndim == 0 or a.shape[0] not in (N1, N1 - 1):
            return f"its series extra_{name} has shape {a.shape}, not one value per sample"
    if not (np.isfinite(t.t).all() and np.all(np.diff(t.t) > 0)):
        return "its time grid t is not finite and increasing"
    if not t.diverged:
        finite = np.isfinite(t.J) and all(np.isfinite(getattr(t, n)).all()
                                          for n in ("q", "v", "u_ff", "u", "e"))
        if not finite:
            return "it holds non-finite values (NaN or inf) but is not marked diverged"
    return None


# ---- a whole folder ----------------------------------------------------------------------

@dataclass(frozen=True)
class Run:
    """A result folder read back: resolved config, summary and the finished trials."""

    directory: Path
    config: dict[str, Any]
    summary: dict[str, Any]
    trials: list[Trial]

    @property
    def J(self) -> np.ndarray:
        return np.array([t.J for t in self.trials])

    @property
    def name(self) -> str:
        return str(self.config.get("name") or self.directory.name)


def read_config(directory: Path) -> dict[str, Any]:
    """DIR/config.yaml as a mapping; `ResultsError` if the folder is not a result folder."""
    directory = Path(directory)
    if not directory.is_dir():
        raise ResultsError(f"result folder {directory} does not exist; give a folder written "
                           "by `ilc-pin run CONFIG --out DIR`")
    config_path = directory / "config.yaml"
    if not config_path.is_file():
        raise ResultsError(f"{directory} is not an ilc-pin result folder: it has no "
                           "config.yaml (give the folder written by `ilc-pin run --out DIR`)")
    try:
        config = yaml.load(config_path.read_text(), Loader=SAFE_LOADER)
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ResultsError(f"cannot read {config_path}: {exc}") from exc
    if not isinstance(config, dict):
        raise ResultsError(f"{config_path} is not a mapping of config sections; it is not "
                           "an ilc-pin config.yaml")
    return config


def read_summary(directory: Path) -> dict[str, Any]:
    """DIR/summary.json as a mapping ({} if there is none); `ResultsError` if damaged."""
    path = Path(directory) / "summary.json"
    if safe_fs.is_link(path):  # it is rewritten next: refused before anything is read
        raise safe_fs.link_error(path, "read")
    if not path.exists():
        return {}
    try:
        if not path.is_file():
            raise ValueError("it is not a regular file")
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ResultsError(f"cannot read {path}: {exc}; delete it (`--resume` writes it "
                           "again from the trial files)") from exc
    if not isinstance(data, dict) or not isinstance(data.get("J", []), list):
        raise ResultsError(f"{path} is not an ilc-pin summary (a JSON object with a list "
                           f"J), it holds a {type(data).__name__}; delete it (`--resume` "
                           "writes it again from the trial files)")
    return data


def summary_mismatch(summary: dict[str, Any], J: list[float],
                     allow_fewer: bool = False) -> str | None:
    """Why summary.json cannot describe trials with costs J, or None.

    An unfinished run may have one trial more than its summary (killed between the two
    writes) or fewer (trial files deleted by hand to redo them); a finished one exactly
    its trials, or fewer with allow_fewer (what `--resume` accepts: it redoes them)."""
    if not summary:
        return None
    listed = summary.get("J", [])
    n, reason = len(J), summary.get("stop_reason")
    unfinished = reason in UNFINISHED
    if n > len(listed) + unfinished or (n < len(listed) and not (unfinished or allow_fewer)):
        return f"summary.json lists {len(listed)} trials ({reason}) but trials/ holds {n}"
    for i, (a, b) in enumerate(zip(listed, J)):
        same = (a is None and not np.isfinite(b)) or (
            isinstance(a, (int, float)) and np.isfinite(b) and abs(a - b) <= 1e-12 * abs(b))
        if not same:
            return f"summary.json gives J = {a} for trial {i}, its trial file J = {b}"
    return None


def with_new_defaults(stored: Any) -> Any:
    """A resolved config written by an earlier version, resolved again by this one: keys
    added since then (e.g. `measurement.latency`) get their defaults, so that a folder
    written before they existed still resumes; every value it has is kept. The stored
    data as it is when it no longer validates (the comparison then shows why)."""
    from ilc_pin.config.sections import parse_config
    from ilc_pin.errors import ConfigError

    if not isinstance(stored, dict):
        return stored
    try:
        again = parse_config(stored).resolved()
    except (ConfigError, ValueError, TypeError):
        return stored
    if "chosen" not in stored:
        again.pop("chosen", None)
    return again


def config_changes(old: Any, new: Any, path: str = "", limit: int = 8) -> list[str]:
    """The differences between two resolved configs as "dotted.path: old -> new" (at most
    `limit`, then "... and k more"). The `chosen` record (what `auto` became) is compared
    only when both have it: a folder written before it existed still resumes; keys added
    to the config since `old` was written count with their defaults (`with_new_defaults`)."""
    if not path and old != new:
        old = with_new_defaults(old)
    if isinstance(old, dict) and isinstance(new, dict) and ("chosen" in old) != ("chosen" in new):
        old, new = ({k: v for k, v in d.items() if k != "chosen"} for d in (old, new))
    found: list[str] = []
    _diff(old, new, path, found)
    if len(found) > limit:
        found = found[:limit] + [f"... and {len(found) - limit} more"]
    return found


def _diff(old: Any, new: Any, path: str, found: list[str]) -> None:
    if isinstance(old, dict) and isinstance(new, dict):
        for key in list(old) + [k for k in new if k not in old]:
            sub = f"{path}.{key}" if path else str(key)
            if key not in new:
                found.append(f"{sub}: {_short(old[key])} -> (absent)")
            elif key not in old:
                found.append(f"{sub}: (absent) -> {_short(new[key])}")
            else:
                _diff(old[key], new[key], sub, found)
    elif isinstance(old, list) and isinstance(new, list) and len(old) == len(new) and any(
            isinstance(x, (dict, list)) for x in old):
        for i, (a, b) in enumerate(zip(old, new)):
            _diff(a, b, f"{path}[{i}]", found)
    elif old != new:
        found.append(f"{path or '(top level)'}: {_short(old)} -> {_short(new)}")


def _short(value: Any) -> str:
    text = json.dumps(value, default=str)
    return text if len(text) <= 60 else text[:57] + "..."


def expected_shape(config: dict[str, Any]) -> TrialShape:
    """What the config of a run says about its trials: N from time (T / dt), nq and nv of
    its robot when the robot can be loaded (else unknown)."""
    N = None
    try:
        N = int(round(float(config["time"]["T"]) / float(config["time"]["dt"])))
    except (KeyError, TypeError, ValueError, ZeroDivisionError):
        pass
    nq = nv = None
    try:
        from ilc_pin.config.sections import parse_config
        from ilc_pin.model.build import build_robot

        robot = build_robot(parse_config(config).robot)
        nq, nv = robot.nq, robot.nv
    except Exception as exc:  # noqa: BLE001 (a config of another version, a moved URDF)
        log.debug("not checking the joint count of the trials: %s", exc)
    return TrialShape(N, nq, nv)


def iter_trials(directory: Path, shape: TrialShape = TrialShape(),
                source: str = "this run") -> Iterator[Trial]:
    """Read the trials of a folder one by one, in order, each checked (`read_trial`) and
    against the first one (same shape, time grid and reference); a trial file after a gap
    in the numbering is a `ResultsError`. Holds one trial at a time."""
    stray = stray_trials(directory)
    for i, path in enumerate(list_trials(directory)):
        trial = read_trial(path, i, shape, source)
        if i == 0:
            shape = shape.merged(TrialShape.of(trial))
            source = f"trial 0 ({path.name})"
        yield trial
    if stray:
        n = len(list_trials(directory))
        raise damaged(stray[0], f"it comes after a gap: {trial_path(directory, n).name} is "
                      "missing, so no run wrote it in order")


def load_run(directory: str | Path, readable_only: bool = False) -> Run:
    """Read a result folder written by `ilc-pin run`; works for interrupted runs too.

    Every trial file is checked (`read_trial`, against the config's N and robot and the
    first trial), and summary.json against the trials; any problem is a `ResultsError`
    naming the file. readable_only: keep the trials before the first unusable one, and
    ignore an unusable summary, with a warning, instead of raising.
    """
    directory = Path(directory)
    config = read_config(directory)
    try:
        summary = read_summary(directory)
    except ResultsError as exc:
        if not readable_only:
            raise
        log.warning("%s; ignoring it", exc)
        summary = {}
    trials: list[Trial] = []
    try:
        for trial in iter_trials(directory, expected_shape(config), "its config.yaml"):
            trials.append(trial)
    except ResultsError as exc:
        if not readable_only:
            raise
        log.warning("%s (skipping it: using the %d trials before it)", exc, len(trials))
        return Run(directory, config, summary, trials)
    problem = summary_mismatch(summary, [t.J for t in trials])
    if problem is not None:
        if not readable_only:
            raise ResultsError(f"{directory}: {problem}; the folder mixes files of different "
                               "runs. Delete the files that do not belong, or start over "
                               "with `--restart`")
        log.warning("%s: %s; ignoring summary.json", directory, problem)
        summary = {}
    return Run(directory, config, summary, trials)
