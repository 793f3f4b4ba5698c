"""Measured trials in: CSV, NPZ, ROS 1 bags, ROS 2 bags (sqlite3 or MCAP) -> `MeasuredLog`.

Formats (docs/measured-data.md has the full description):

- CSV: optional `# key: value` comment lines, then a header row
  `t,q_<joint>,...[,v_<joint>,...][,u_<joint>,...]` and one row per sample; `t` [s],
  `q` [rad], `v` [rad/s], `u` the input as logged. Joint names as in the URDF.
- NPZ: arrays `t` (M,), `q` (M, n), optional `v`, `u` (M, n), `joint_names` (n,) (without
  it the columns are taken in the model's joint order), optional `command_t0` (scalar).
- ROS: `sensor_msgs/msg/JointState` on a topic (default `/joint_states`) of a ROS 1 `.bag`,
  a ROS 2 bag folder (or its `.db3` / `.mcap` file), read with rosbags (extra `ilc_pin[ros]`).
  Time is the header stamp (the bag's receive time when every stamp is zero); `velocity`
  gives v and `effort` gives u when every message carries them; the stamp of the first
  std_msgs/msg/Header on `/ilc_pin/command_start`, if any, gives command_t0.

Joint names are mapped to the model's order; extra joints are ignored.
"""

from __future__ import annotations

import hashlib
import io
import logging
import re
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ilc_pin.errors import MeasuredDataError

log = logging.getLogger(__name__)

#: File types read_measured understands, by extension (a folder is a ROS 2 bag).
FORMATS = {".csv": "CSV", ".npz": "NPZ", ".bag": "ROS 1 bag", ".db3": "ROS 2 bag (sqlite3)",
           ".mcap": "ROS 2 bag (MCAP)"}


@dataclass(frozen=True)
class MeasuredLog:
    """A recorded trial as logged.

    t: (M,) [s] strictly increasing log time; q: (M, nv) [rad] in the model's joint order;
    v: (M, nv) [rad/s] or None; u: (M, nv) (the input as logged, e.g. effort [N m]) or None;
    joint_names: the model's joint names, the column order of q, v, u; source: where it came
    from (a path, or "recording"); command_t0: the log time [s] at which the controller
    started playing the command, if the log says so (else None).
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray | None
    u: np.ndarray | None
    joint_names: tuple[str, ...]
    source: str
    command_t0: float | None = None

    @property
    def rate_hz(self) -> float:
        """Median sample rate [Hz]."""
        return float(1.0 / np.median(np.diff(self.t)))


def read_measured(path: str | Path, joint_names: Sequence[str],
                  topic: str = "/joint_states") -> MeasuredLog:
    """Read a measured trial; the format comes from the extension (a folder: a ROS 2 bag).

    joint_names: the model's joints, in its order; the result's columns follow it.
    Raises MeasuredDataError (one paragraph saying how to fix it) on any problem.
    """
    path = Path(path)
    names = tuple(joint_names)
    if not path.exists():
        raise MeasuredDataError(f"measured file not found: {path}")
    kind = "folder" if path.is_dir() else path.suffix.lower()
    if kind not in FORMATS and kind != "folder":
        raise MeasuredDataError(
            f"{path}: unknown measured file type '{path.suffix or '(no extension)'}'; "
            f"supported: {', '.join(f'{k} ({v})' for k, v in FORMATS.items())}, or a ROS 2 bag "
            "folder. Convert the log to CSV with a header t,q_<joint>,... (see "
            "docs/measured-data.md).")
    try:
        if kind == ".csv":
            log_ = _read_csv(path, names)
        elif kind == ".npz":
            log_ = _read_npz(path, names)
        else:
            from ilc_pin.io.rosbag import read_bag

            t, q, v, u, t0 = read_bag(path, names, topic)
            log_ = MeasuredLog(t, q, v, u, names, str(path), _command_t0(path, t0))
    except MeasuredDataError:
        raise
    except (ValueError, TypeError, OSError, KeyError, IndexError, EOFError,
            zipfile.BadZipFile, UnicodeDecodeError) as exc:
        raise MeasuredDataError(f"{path}: cannot read it as {FORMATS.get(kind, 'a ROS 2 bag')}: "
                                f"{_one_line(exc)}. Check the file (docs/measured-data.md "
                                "describes the formats).") from None
    return validated(log_)


def validated(m: MeasuredLog) -> MeasuredLog:
    """Check shapes, finiteness and strictly increasing time; MeasuredDataError if not."""
    src, n = m.source, len(m.joint_names)
    t = _numbers(src, "t", m.t)
    if t.ndim != 1 or len(t) < 2:
        raise MeasuredDataError(f"{src}: the time column must be one value per sample with at "
                                f"least 2 samples, got shape {t.shape}")
    arrays = {"q": m.q, "v": m.v, "u": m.u}
    for key, a in arrays.items():
        if a is None:
            continue
        if np.shape(a) != (len(t), n):
            raise MeasuredDataError(
                f"{src}: '{key}' has shape {np.shape(a)}, expected ({len(t)}, {n}): one row per "
                f"time stamp and one column per joint ({', '.join(m.joint_names)})")
    _finite(src, "t", t[:, None], ("t",), t)
    arrays = {k: None if a is None else _numbers(src, k, a) for k, a in arrays.items()}
    for key, a in arrays.items():
        if a is not None:
            _finite(src, key, a, m.joint_names, t)
    dt = np.diff(t)
    if (dt <= 0).any():
        k = int(np.argmax(dt <= 0)) + 1
        raise MeasuredDataError(
            f"{src}: timestamps are not strictly increasing at sample {k}: t[{k - 1}] = "
            f"{float(t[k - 1])!r} s, t[{k}] = {float(t[k])!r} s. Sort the samples by time and "
            "remove repeated samples before giving the log.")
    if m.command_t0 is not None and not np.isfinite(m.command_t0):
        raise MeasuredDataError(f"{src}: command_t0 is {m.command_t0}, not a finite log time")
    return MeasuredLog(t, arrays["q"], arrays["v"], arrays["u"], m.joint_names, src,
                       None if m.command_t0 is None else float(m.command_t0))


def _numbers(src: str, key: str, a: object) -> np.ndarray:
    try:
        return np.asarray(a, dtype=float)
    except (ValueError, TypeError):
        raise MeasuredDataError(f"{src}: '{key}' must hold numbers") from None


def _finite(src: str, key: str, a: np.ndarray, names: Sequence[str], t: np.ndarray) -> None:
    bad = ~np.isfinite(a)
    if bad.any():
        k, j = (int(i) for i in np.argwhere(bad)[0])
        col = key if key == "t" else f"{key}_{names[j]}"
        when = "" if key == "t" else f" (t = {float(t[k])!r} s)"
        raise MeasuredDataError(
            f"{src}: sample {k}{when} of '{col}' is {float(a[k, j])!r} ({int(bad.sum())} "
            "non-finite values in all). Remove or repair the samples with missing values; the "
            "learner needs a complete record of the trial.")


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


# ---- CSV ---------------------------------------------------------------------------------

_COLUMN = re.compile(r"^([qvu])_(.+)$")


def _read_csv(path: Path, names: tuple[str, ...]) -> MeasuredLog:
    text = path.read_text(encoding="utf-8-sig")  # a BOM (spreadsheet export) is dropped
    lines = text.splitlines()
    meta: dict[str, str] = {}
    i = 0
    while i < len(lines) and (lines[i].startswith("#") or not lines[i].strip()):
        key, sep, value = lines[i].lstrip("#").partition(":")
        if sep:
            meta[key.strip()] = value.strip()
        i += 1
    if i == len(lines):
        raise MeasuredDataError(f"{path}: no header row; the first line must be "
                                "t,q_<joint>,...[,v_<joint>,...][,u_<joint>,...]")
    header = [h.strip() for h in lines[i].split(",")]
    columns = _csv_columns(path, header, names)
    body = "\n".join(lines[i + 1:])
    if not body.strip():
        raise MeasuredDataError(f"{path}: the header has no sample rows under it")
    data = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2, comments="#", dtype=float)
    if data.shape[1] != len(header):
        raise MeasuredDataError(f"{path}: rows have {data.shape[1]} values but the header names "
                                f"{len(header)} columns")
    t = data[:, columns["t"][0]]
    parts = {k: data[:, columns[k]] if k in columns else None for k in "qvu"}
    return MeasuredLog(t, parts["q"], parts["v"], parts["u"], names, str(path),
                       _command_t0(path, meta.get("command_t0")))


def _csv_columns(path: Path, header: list[str], names: tuple[str, ...]) -> dict[str, list[int]]:
    """Column indices of t and of q, v, u in the model's joint order."""
    form = "t,q_<joint>,...[,v_<joint>,...][,u_<joint>,...]"
    if len(set(header)) != len(header):
        dup = sorted({h for h in header if header.count(h) > 1})
        raise MeasuredDataError(f"{path}: repeated column(s) {dup} in the header")
    if "t" not in header:
        raise MeasuredDataError(f"{path}: no 't' column in the header {header[:8]}; the header "
                                f"must be {form}")
    found: dict[str, dict[str, int]] = {"q": {}, "v": {}, "u": {}}
    for j, h in enumerate(header):
        match = _COLUMN.match(h)
        if match:
            found[match.group(1)][match.group(2)] = j
        elif h != "t":
            raise MeasuredDataError(f"{path}: column '{h}' is not t, q_<joint>, v_<joint> or "
                                    f"u_<joint>; the header must be {form}")
    columns = {"t": [header.index("t")]}
    for key, by_name in found.items():
        if key != "q" and not by_name:
            continue
        missing = [n for n in names if n not in by_name]
        if missing:
            raise MeasuredDataError(
                f"{path}: no column {key}_{missing[0]} for the model's joint '{missing[0]}' "
                f"(missing: {', '.join(missing)}); the log has {key}_ columns for "
                f"{sorted(by_name) or 'no joint'}. Joint names must be those of the URDF: "
                f"{', '.join(names)}.")
        columns[key] = [by_name[n] for n in names]
    return columns


def _command_t0(path: Path, value: object) -> float | None:
    if value is None:
        return None
    try:
        out = float(np.asarray(value, dtype=float).reshape(()))
    except (ValueError, TypeError):
        raise MeasuredDataError(f"{path}: command_t0 must be one number (the log time [s] at "
                                f"which the command started), got {value!r}") from None
    if not np.isfinite(out):
        raise MeasuredDataError(f"{path}: command_t0 is {out}, not a finite time")
    return out


# ---- NPZ ---------------------------------------------------------------------------------

def _read_npz(path: Path, names: tuple[str, ...]) -> MeasuredLog:
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    unknown = sorted(set(arrays) - {"t", "q", "v", "u", "joint_names", "command_t0"})
    if unknown or "t" not in arrays or "q" not in arrays:
        raise MeasuredDataError(
            f"{path}: an NPZ log holds arrays t (M,), q (M, n), optional v, u (M, n), "
            f"joint_names (n,) and command_t0; it has {sorted(arrays)}"
            + (f" (unknown: {unknown})" if unknown else ""))
    q = arrays["q"]
    if q.ndim != 2:
        raise MeasuredDataError(f"{path}: 'q' must be 2-D (samples x joints), got shape "
                                f"{q.shape}")
    if "joint_names" in arrays:
        logged = arrays["joint_names"]
        if logged.ndim != 1 or logged.dtype.kind != "U" or len(logged) != q.shape[1]:
            raise MeasuredDataError(
                f"{path}: 'joint_names' must be {q.shape[1]} strings, one per column of q, got "
                f"{logged.dtype} of shape {logged.shape}")
        logged_names = [str(s) for s in logged]
    elif q.shape[1] == len(names):
        logged_names = list(names)
    else:
        raise MeasuredDataError(f"{path}: no 'joint_names' and q has {q.shape[1]} columns for "
                                f"{len(names)} joints; add joint_names to the file")
    missing = [n for n in names if n not in logged_names]
    if missing:
        raise MeasuredDataError(
            f"{path}: the model's joint '{missing[0]}' is not in the log (missing: "
            f"{', '.join(missing)}); the log has {logged_names}. Joint names must be those of "
            f"the URDF: {', '.join(names)}.")
    cols = [logged_names.index(n) for n in names]
    for key in ("t", "v", "u"):
        a = arrays.get(key)
        if a is not None and a.dtype.kind not in "fiu":
            raise MeasuredDataError(f"{path}: '{key}' must hold numbers, got dtype {a.dtype}")
    if q.dtype.kind not in "fiu":
        raise MeasuredDataError(f"{path}: 'q' must hold numbers, got dtype {q.dtype}")

    def pick(key: str) -> np.ndarray | None:
        a = arrays.get(key)
        if a is None:
            return None
        if a.shape != q.shape:
            raise MeasuredDataError(f"{path}: '{key}' has shape {a.shape}, q has {q.shape}; "
                                    "they must match")
        return a[:, cols]

    return MeasuredLog(arrays["t"], q[:, cols], pick("v"), pick("u"), names, str(path),
                       _command_t0(path, arrays.get("command_t0")))


# ---- identity ----------------------------------------------------------------------------

def file_digest(path: str | Path) -> str:
    """sha256 (hex) of a file, or of a folder's files (relative names and contents, sorted;
    a ROS 2 bag's .db3 / .mcap file counts as its folder): the identity of a measured trial,
    to refuse the same file given twice."""
    path = Path(path)
    if path.suffix.lower() in (".db3", ".mcap") and (path.parent / "metadata.yaml").is_file():
        path = path.parent  # a ROS 2 bag's file stands for its folder: one trial, one digest
    h = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for p in files:
        if path.is_dir():
            h.update(str(p.relative_to(path)).encode() + b"\0")
        with p.open("rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()
