"""Write a `MeasuredLog` in the formats `read_measured` reads: CSV, NPZ, ROS 1 / ROS 2 bags.

Used by stand-in robot programs (a simulated or MuJoCo robot that logs like a real one) and
to make the example trials. Files are written next to their place and moved into it, so a
reader never sees half a file.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ilc_pin import safe_fs
from ilc_pin.io import rosbag
from ilc_pin.errors import MeasuredDataError
from ilc_pin.io.measured import MeasuredLog


def write_csv(path: str | Path, log: MeasuredLog) -> Path:
    """Header `t,q_<joint>,...[,v_<joint>,...][,u_<joint>,...]`, one row per sample; t with
    nanosecond resolution, values with 10 significant digits; `# command_t0: <s>` first when
    the log has it."""
    path = Path(path)
    names = log.joint_names
    header = ["t"] + [f"q_{n}" for n in names]
    blocks = [log.t[:, None], log.q]
    for key, a in (("v", log.v), ("u", log.u)):
        if a is not None:
            header += [f"{key}_{n}" for n in names]
            blocks.append(a)
    data = np.hstack(blocks)
    fmt = ["%.9f"] + ["%.10g"] * (data.shape[1] - 1)
    comment = "" if log.command_t0 is None else f"# command_t0: {log.command_t0!r}\n"
    with _atomic(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(comment)
            np.savetxt(f, data, fmt=fmt, delimiter=",", header=",".join(header), comments="")
    return path


def write_npz(path: str | Path, log: MeasuredLog) -> Path:
    """Arrays t, q, joint_names and, when present, v, u, command_t0 (uncompressed)."""
    path = Path(path)
    arrays = {"t": log.t, "q": log.q, "joint_names": np.array(log.joint_names, dtype=str)}
    arrays |= {k: a for k, a in (("v", log.v), ("u", log.u)) if a is not None}
    if log.command_t0 is not None:
        arrays["command_t0"] = np.array(log.command_t0)
    with _atomic(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
    return path


def write_bag(path: str | Path, log: MeasuredLog, storage: rosbag.Storage = "ros1",
              topic: str = "/joint_states", compress: bool = False) -> Path:
    """sensor_msgs/msg/JointState messages: a ROS 1 .bag file (`storage="ros1"`) or a ROS 2 bag
    folder (`"sqlite3"` or `"mcap"`); header stamp and receive time are t; command_t0 is a
    std_msgs/msg/Header on /ilc_pin/command_start; compress: bz2 chunks (ROS 1), zstd (ROS 2). Needs
    rosbags."""
    return rosbag.write_bag(path, log.t, log.q, log.joint_names, log.v, log.u, storage, topic,
                            log.command_t0, compress)


def write_log(path: str | Path, log: MeasuredLog, topic: str = "/joint_states") -> Path:
    """Write by the extension: .csv, .npz, .bag (ROS 1), .db3 (a ROS 2 sqlite3 bag folder named
    after the file's stem) or .mcap (a ROS 2 MCAP bag folder); returns what was written."""
    path = Path(path)
    ext = path.suffix.lower()
    if ext == ".csv":
        return write_csv(path, log)
    if ext == ".npz":
        return write_npz(path, log)
    if ext == ".bag":
        return write_bag(path, log, "ros1", topic)
    if ext in (".db3", ".mcap"):
        return write_bag(path.with_suffix(""), log, "sqlite3" if ext == ".db3" else "mcap", topic)
    raise MeasuredDataError(f"{path}: cannot write a log of type '{ext}'; use .csv, .npz, .bag, "
                            ".db3 or .mcap")


class _atomic:
    """Context: a temporary file beside `path`, fsynced and moved onto it on success."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __enter__(self) -> str:
        # never through a link: one at path is refused, the temporary is O_EXCL (safe_fs)
        fd, self.tmp = safe_fs.temporary_beside(self.path)
        os.close(fd)
        return self.tmp

    def __exit__(self, exc_type: object, *_: object) -> None:
        if exc_type is None:
            with open(self.tmp, "rb+") as f:
                os.fsync(f.fileno())
            os.replace(self.tmp, self.path)
        elif os.path.exists(self.tmp):
            os.remove(self.tmp)
