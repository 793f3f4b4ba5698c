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
  gives v and `effort` gives u when every message carries them; the stamp of the
  std_msgs/msg/Header on `/ilc_pin/command_start`, if any, gives command_t0
  (limits: docs/guide/measured-logs.md).

Joint names are mapped to the model's order; extra joints are ignored.
"""

from __future__ import annotations

import hashlib
import io
import logging
import os
import re
import stat
import warnings
import zipfile
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import BinaryIO

import numpy as np

from ilc_pin.errors import MeasuredDataError, cut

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


#: The default size budget of a measured log [MB]: a file (or a bag folder's files) larger
#: than this is refused before it is parsed; `max_mb` (`ilc-pin step --max-log-mb`) raises it.
#: Compressed formats count what they unpack to (NPZ arrays, bag messages).
MAX_LOG_MB = 64.0
#: The longest line a CSV log may have [characters]: comment, header and sample rows.
MAX_LINE_CHARS = 65_536
#: The largest magnitude a logged q, v or u may have, and a logged time t [s]: beyond them
#: the numbers are not a robot's motion (and would overflow the resampling).
MAX_VALUE = 1e6
MAX_TIME = 1e11
#: The most entries a ROS 2 bag folder may hold (it is walked before it is read).
MAX_BAG_FILES = 1000
#: The flag that raises the size budget, named in the refusal.
BUDGET_FLAG = "--max-log-mb"


def read_measured(path: str | Path, joint_names: Sequence[str],
                  topic: str = "/joint_states", max_mb: float = MAX_LOG_MB) -> MeasuredLog:
    """Read a measured trial; the format comes from the extension (a folder: a ROS 2 bag).

    joint_names: the model's joints, in its order; the result's columns follow it.
    max_mb: the size budget [MB] (MAX_LOG_MB). Only a regular file or a folder of regular
    files is opened (a FIFO, a device or a link to one is refused before it is opened).
    Raises MeasuredDataError (one paragraph saying how to fix it) on any problem.
    """
    path = Path(path)
    names = tuple(joint_names)
    where = cut(path, 160)
    if not 0 < max_mb < 1e9:
        raise MeasuredDataError(f"{BUDGET_FLAG} must be a positive size in MB (below 1e9), "
                                f"got {cut(max_mb)}")
    limit = int(max_mb * 1e6)
    kind = _kind(path, where)
    if kind not in FORMATS and kind != "folder":
        raise MeasuredDataError(
            f"{where}: unknown measured file type '{cut(path.suffix or '(no extension)')}'; "
            f"supported: {', '.join(f'{k} ({v})' for k, v in FORMATS.items())}, or a ROS 2 bag "
            "folder. Convert the log to CSV with a header t,q_<joint>,... (see "
            "docs/measured-data.md).")
    _check_budget(where, _size(path, where), limit)
    try:
        if kind in (".csv", ".npz"):
            with open_regular(path, where) as f:
                _check_budget(where, os.fstat(f.fileno()).st_size, limit)
                log_ = (_read_csv(f, where, names, limit) if kind == ".csv"
                        else _read_npz(f, where, names, limit))
        else:
            from ilc_pin.io.rosbag import read_bag

            t, q, v, u, t0 = read_bag(path, names, topic, limit,
                                      f"raise the budget with {BUDGET_FLAG}")
            log_ = MeasuredLog(t, q, v, u, names, str(path), _command_t0(where, t0))
    except MeasuredDataError:
        raise
    except (ValueError, TypeError, OSError, KeyError, IndexError, EOFError,
            zipfile.BadZipFile, UnicodeDecodeError, MemoryError) as exc:
        raise MeasuredDataError(f"{where}: cannot read it as "
                                f"{FORMATS.get(kind, 'a ROS 2 bag')}: {cut(_one_line(exc), 240)}. "
                                "Check the file (docs/measured-data.md describes the "
                                "formats).") from None
    return validated(replace(log_, source=str(path)))


def _kind(path: Path, where: str) -> str:
    """The file type by extension, "folder" for a folder; refuses what is no regular file."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise MeasuredDataError(f"measured file not found: {where}") from None
    except OSError as exc:
        raise MeasuredDataError(f"{where}: cannot read the measured file: "
                                f"{exc.strerror or exc}") from None
    if stat.S_ISDIR(st.st_mode):
        return "folder"
    _check_regular(st.st_mode, where)
    return path.suffix.lower()


def _check_regular(mode: int, where: str) -> None:
    if not stat.S_ISREG(mode):
        what = ("a FIFO (named pipe)" if stat.S_ISFIFO(mode) else
                "a character device" if stat.S_ISCHR(mode) else
                "a block device" if stat.S_ISBLK(mode) else
                "a socket" if stat.S_ISSOCK(mode) else "a link or a special file")
        raise MeasuredDataError(
            f"{where} is {what}, not a regular file: a measured trial is read from a file "
            "on disk (or a ROS 2 bag folder); let the logger finish writing, then give the "
            "file it wrote.")


def open_regular(path: Path, where: str) -> BinaryIO:
    """`path` opened for reading only if it is a regular file: the real path opened without
    following a link and without blocking (a FIFO swapped in is not waited on), and checked
    again on the open file."""
    try:
        fd = os.open(os.path.realpath(path),
                     os.O_RDONLY | os.O_NONBLOCK | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError as exc:
        raise MeasuredDataError(f"{where}: cannot open the measured file: "
                                f"{exc.strerror or exc}") from None
    try:
        _check_regular(os.fstat(fd).st_mode, where)
    except BaseException:
        os.close(fd)
        raise
    return os.fdopen(fd, "rb")


def _size(path: Path, where: str) -> int:
    """Bytes of a file, or of a folder's files (each must be a regular file)."""
    if not path.is_dir():
        return os.stat(path).st_size
    if not (path / "metadata.yaml").is_file():
        raise MeasuredDataError(f"{where}: a folder is read as a ROS 2 bag, but it has no "
                                "metadata.yaml; give the bag's folder or one of its files")
    total, seen = 0, 0
    for root, dirs, files in os.walk(path):
        seen += len(files) + len(dirs)
        if seen > MAX_BAG_FILES:
            raise MeasuredDataError(f"{where}: the folder holds more than {MAX_BAG_FILES} "
                                    "files and folders; a ROS 2 bag folder holds its "
                                    "metadata.yaml and a few .db3 / .mcap files")
        for name in files + dirs:
            st = os.lstat(os.path.join(root, name))
            if stat.S_ISDIR(st.st_mode):
                continue
            _check_regular(st.st_mode, cut(os.path.join(root, name), 160))
            total += st.st_size
    return total


def _check_budget(where: str, size: int, limit: int) -> None:
    if size > limit:
        raise MeasuredDataError(
            f"{where}: the log is {size / 1e6:.1f} MB, more than the size budget of "
            f"{limit / 1e6:g} MB for a measured trial; record only the trial (from just "
            f"before the command starts to just after it ends), or raise the budget with "
            f"{BUDGET_FLAG} (e.g. {BUDGET_FLAG} {max(2 * limit, size) / 1e6:.0f}).")


def validated(m: MeasuredLog) -> MeasuredLog:
    """Check shapes, finiteness and strictly increasing time; MeasuredDataError if not."""
    src, n = cut(m.source, 160), len(m.joint_names)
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
    _finite(src, "t", t[:, None], ("t",), t, MAX_TIME)
    arrays = {k: None if a is None else _numbers(src, k, a) for k, a in arrays.items()}
    for key, a in arrays.items():
        if a is not None:
            _finite(src, key, a, m.joint_names, t, MAX_VALUE)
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


def _finite(src: str, key: str, a: np.ndarray, names: Sequence[str], t: np.ndarray,
            bound: float) -> None:
    """MeasuredDataError at the first value that is not finite or larger than `bound`."""
    with np.errstate(invalid="ignore"):
        bad = ~(np.abs(a) <= bound)
    if bad.any():
        k, j = (int(i) for i in np.argwhere(bad)[0])
        col = key if key == "t" else f"{key}_{names[j]}"
        when = "" if key == "t" else f" (t = {float(t[k])!r} s)"
        value = float(a[k, j])
        if not np.isfinite(value):
            raise MeasuredDataError(
                f"{src}: sample {k}{when} of '{col}' is {value!r} "
                f"({int((~np.isfinite(a)).sum())} non-finite values in all). Remove or repair "
                "the samples with missing values; the learner needs a complete record of the "
                "trial.")
        unit = ("times in seconds (Unix time is about 1.7e9 s; nanoseconds must be "
                "divided by 1e9)" if key == "t" else "q in rad, v in rad/s and u as the "
                "controller's input")
        raise MeasuredDataError(
            f"{src}: sample {k}{when} of '{col}' is {value!r}, beyond the largest value a "
            f"log may hold ({bound:g}; {int(bad.sum())} such values in all); a log gives "
            f"{unit}. Check the logger's units and the column.")


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


# ---- CSV ---------------------------------------------------------------------------------

_COLUMN = re.compile(r"^([qvu])_(.+)$")


def _read_csv(f: BinaryIO, where: str, names: tuple[str, ...], limit: int) -> MeasuredLog:
    """A CSV log from the open binary file `f`: lines checked first (length, NUL bytes),
    comment lines and header read line by line, the rows parsed straight from the file (no
    copy of the text is kept: memory is the arrays' own)."""
    _check_lines(f, where, limit)
    text = io.TextIOWrapper(f, encoding="utf-8-sig", newline=None)  # a BOM is dropped
    meta: dict[str, str] = {}
    line, row = text.readline(), 1
    while line and (line.startswith("#") or not line.strip()):
        key, sep, value = line.lstrip("#").partition(":")
        key, value = key.strip(), value.strip()
        if sep and key in meta and meta[key] != value:
            raise MeasuredDataError(
                f"{where}: the comment line '{cut(key)}' appears twice with different values "
                f"('{cut(meta[key])}' and '{cut(value)}', line {row}); keep the one that is "
                "true for this trial")
        if sep:
            meta[key] = value
        line, row = text.readline(), row + 1
    if not line:
        raise MeasuredDataError(f"{where}: no header row; the first line must be "
                                "t,q_<joint>,...[,v_<joint>,...][,u_<joint>,...]")
    header = [h.strip() for h in line.split(",")]
    columns = _csv_columns(where, header, names)
    with warnings.catch_warnings():  # no rows: numpy warns, the size check below says it
        warnings.simplefilter("ignore", UserWarning)
        data = np.loadtxt(text, delimiter=",", ndmin=2, comments="#", dtype=float)
    if data.size == 0:
        raise MeasuredDataError(f"{where}: the header has no sample rows under it")
    if data.shape[1] != len(header):
        raise MeasuredDataError(f"{where}: rows have {data.shape[1]} values but the header "
                                f"names {len(header)} columns")
    t = data[:, columns["t"][0]]
    parts = {k: data[:, columns[k]] if k in columns else None for k in "qvu"}
    return MeasuredLog(t, parts["q"], parts["v"], parts["u"], names, where,
                       _command_t0(where, meta.get("command_t0")))


def _check_lines(f: BinaryIO, where: str, limit: int, block: int = 1 << 20) -> None:
    """MeasuredDataError if a line of the file is longer than MAX_LINE_CHARS, the file holds
    NUL bytes (binary data, not text) or more than `limit` bytes (whatever its size said);
    reads it once in blocks, then rewinds."""
    line_start, line_no, offset = 0, 1, 0
    while chunk := f.read(block):
        buf = np.frombuffer(chunk, dtype=np.uint8)
        if (buf == 0).any():
            at = offset + int(np.argmax(buf == 0))
            raise MeasuredDataError(
                f"{where}: the file holds NUL bytes (the first at byte {at}): it is binary "
                "data, not a CSV text log (t,q_<joint>,... rows); give the logger's CSV "
                "export, or the log as .npz or a ROS bag with the matching extension.")
        ends = offset + np.flatnonzero(buf == 10)
        bounds = np.concatenate([[line_start], ends + 1])
        lengths = np.diff(bounds) - 1
        if len(lengths) and lengths.max() > MAX_LINE_CHARS:
            _long_line(where, line_no + int(np.argmax(lengths)))
        if len(ends):
            line_start = int(ends[-1]) + 1
        line_no += len(ends)
        offset += len(chunk)
        _check_budget(where, offset, limit)
        if offset - line_start > MAX_LINE_CHARS:
            _long_line(where, line_no)
    f.seek(0)


def _long_line(where: str, line_no: int) -> None:
    raise MeasuredDataError(
        f"{where}: line {line_no} is longer than {MAX_LINE_CHARS} characters; a CSV log has "
        "one short line per sample (t,q_<joint>,... with one value per column). Check that "
        "the file is a CSV export and that its lines end with newlines.")


def _csv_columns(path: str, header: list[str], names: tuple[str, ...]) -> dict[str, list[int]]:
    """Column indices of t and of q, v, u in the model's joint order."""
    form = "t,q_<joint>,...[,v_<joint>,...][,u_<joint>,...]"
    if len(set(header)) != len(header):
        dup = sorted(h for h, n in Counter(header).items() if n > 1)
        raise MeasuredDataError(f"{path}: repeated column(s) {cut(dup)} in the header")
    if "t" not in header:
        raise MeasuredDataError(f"{path}: no 't' column in the header {cut(header[:8])}; the "
                                f"header must be {form}")
    found: dict[str, dict[str, int]] = {"q": {}, "v": {}, "u": {}}
    for j, h in enumerate(header):
        match = _COLUMN.match(h)
        if match:
            found[match.group(1)][match.group(2)] = j
        elif h != "t":
            raise MeasuredDataError(f"{path}: column '{cut(h)}' is not t, q_<joint>, v_<joint> or "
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
                f"{cut(sorted(by_name) or 'no joint', 240)}. Joint names must be those of the "
                f"URDF: {', '.join(names)}.")
        columns[key] = [by_name[n] for n in names]
    return columns


def _command_t0(path: str, value: object) -> float | None:
    if value is None:
        return None
    try:
        out = float(np.asarray(value, dtype=float).reshape(()))
    except (ValueError, TypeError):
        raise MeasuredDataError(f"{path}: command_t0 must be one number (the log time [s] at "
                                f"which the command started), got {cut(repr(value))}") from None
    if not np.isfinite(out):
        raise MeasuredDataError(f"{path}: command_t0 is {out}, not a finite time")
    return out


# ---- NPZ ---------------------------------------------------------------------------------

def _read_npz(f: BinaryIO, path: str, names: tuple[str, ...], limit: int) -> MeasuredLog:
    """An NPZ log from the open file `f`; its arrays' unpacked size counts in the budget."""
    with zipfile.ZipFile(f) as archive:
        members = archive.infolist()
        _check_budget(path, sum(m.file_size for m in members), limit)
        if len(members) > 16:
            raise MeasuredDataError(f"{path}: the archive holds {len(members)} files; an NPZ "
                                    "log holds at most the arrays t, q, v, u, joint_names and "
                                    "command_t0")
    f.seek(0)
    with np.load(f, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    unknown = sorted(set(arrays) - {"t", "q", "v", "u", "joint_names", "command_t0"})
    if unknown or "t" not in arrays or "q" not in arrays:
        raise MeasuredDataError(
            f"{path}: an NPZ log holds arrays t (M,), q (M, n), optional v, u (M, n), "
            f"joint_names (n,) and command_t0; it has {cut(sorted(arrays), 240)}"
            + (f" (unknown: {cut(unknown, 160)})" if unknown else ""))
    q = arrays["q"]
    if q.ndim != 2:
        raise MeasuredDataError(f"{path}: 'q' must be 2-D (samples x joints), got shape "
                                f"{q.shape}")
    if "joint_names" in arrays:
        logged = arrays["joint_names"]
        if logged.ndim != 1 or logged.dtype.kind != "U" or len(logged) != q.shape[1]:
            raise MeasuredDataError(
                f"{path}: 'joint_names' must be {q.shape[1]} strings, one per column of q, got "
                f"{cut(logged.dtype)} of shape {logged.shape}")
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
            f"{', '.join(missing)}); the log has {cut(logged_names, 240)}. Joint names must be "
            "those of "
            f"the URDF: {', '.join(names)}.")
    cols = [logged_names.index(n) for n in names]
    for key in ("t", "v", "u"):
        a = arrays.get(key)
        if a is not None and a.dtype.kind not in "fiu":
            raise MeasuredDataError(f"{path}: '{key}' must hold numbers, got dtype {cut(a.dtype)}")
    if q.dtype.kind not in "fiu":
        raise MeasuredDataError(f"{path}: 'q' must hold numbers, got dtype {cut(q.dtype)}")

    def pick(key: str) -> np.ndarray | None:
        a = arrays.get(key)
        if a is None:
            return None
        if a.shape != q.shape:
            raise MeasuredDataError(f"{path}: '{key}' has shape {a.shape}, q has {q.shape}; "
                                    "they must match")
        return a[:, cols]

    return MeasuredLog(arrays["t"], q[:, cols], pick("v"), pick("u"), names, path,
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
        with open_regular(p, cut(p, 160)) as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()
