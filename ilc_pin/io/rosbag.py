"""ROS bags in and out (sensor_msgs/msg/JointState), with rosbags: pure Python, no ROS install.

rosbags is the optional extra `ilc_pin[ros]` and is imported only here, when a bag is used.
Reading: a ROS 1 `.bag`, a ROS 2 bag folder (sqlite3 or MCAP storage; its `.db3` or `.mcap`
file names the folder), or a bare `.mcap` file without metadata.yaml.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np

from ilc_pin.errors import MeasuredDataError, cut

JOINT_STATE = "sensor_msgs/msg/JointState"
Storage = Literal["ros1", "sqlite3", "mcap"]


def _rosbags() -> Any:
    try:
        import rosbags.highlevel
        import rosbags.rosbag1
        import rosbags.rosbag2
        import rosbags.typesys
    except ImportError:
        raise MeasuredDataError(
            "reading or writing ROS bags needs the optional package rosbags, which is not "
            "installed; install the extra with `pip install 'ilc_pin[ros]'` (pure Python, no "
            "ROS needed), or convert the log to CSV (see docs/measured-data.md).") from None
    return rosbags


#: Topic of the command's start: std_msgs/msg/Header messages whose stamp is the log time at
#: which the controller started playing the command (two different stamps are an error).
COMMAND_TOPIC = "/ilc_pin/command_start"
HEADER = "std_msgs/msg/Header"


def read_bag(path: Path, names: Sequence[str], topic: str, limit: int | None = None,
             raise_budget: str = "raise the budget"
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None,
                        float | None]:
    """(t, q, v, u, command_t0) of the JointState messages on `topic`, columns in the order of
    `names`.

    t: header stamps [s] (receive times if every stamp is zero), sorted; v from `velocity`
    and u from `effort` when every used message has them for every joint, else None;
    command_t0 [s]: the stamp of the messages on COMMAND_TOPIC, if the bag has them (two
    different stamps are an error). limit: the size budget [bytes] of the messages read
    (unpacked); MeasuredDataError once they exceed it, which says how to `raise_budget`.
    """
    rb = _rosbags()
    where = cut(path, 160)
    starts: list[int] = []
    try:
        rows = list(_budgeted(_messages(rb, path, topic, starts), where, limit,
                              raise_budget))
    except MeasuredDataError:
        raise
    except Exception as exc:  # noqa: BLE001 (a damaged bag fails anywhere in its readers:
        # rosbags' own errors, zstd/bz2/lz4 chunks, struct, KeyError, UnicodeDecodeError)
        raise MeasuredDataError(f"{where}: not a readable ROS bag: {cut(_text(exc), 240)} "
                                f"({type(exc).__name__}). Give a ROS 1 .bag file, a ROS 2 bag "
                                "folder (with metadata.yaml) or an .mcap file; record the "
                                "trial again if the file was damaged.") from None
    if len(set(starts)) > 1:
        raise MeasuredDataError(
            f"{where}: the bag has {len(set(starts))} different command start stamps on "
            f"{COMMAND_TOPIC} (first {min(starts) * 1e-9:.6f} s, last {max(starts) * 1e-9:.6f} "
            "s); one trial has one start: publish it once, or record one trial per bag")
    t0 = starts[0] * 1e-9 if starts else None
    return (*_assemble(where, topic, rows, tuple(names)), t0)


def _budgeted(rows: Iterator[tuple[int, int, Any, int]], where: str, limit: int | None,
              raise_budget: str) -> Iterator[tuple[int, int, Any]]:
    """The rows, while the message bytes read stay within `limit`."""
    total = 0
    for stamp, header, msg, size in rows:
        total += size
        if limit is not None and total > limit:
            raise MeasuredDataError(
                f"{where}: the bag's messages unpack to more than the size budget of "
                f"{limit / 1e6:g} MB for a measured trial; record only the trial, or "
                f"{raise_budget}.")
        yield stamp, header, msg


def _text(exc: BaseException) -> str:
    return " ".join(str(exc).split()).rstrip(".") or type(exc).__name__


def _bag_root(path: Path) -> Path | None:
    """The ROS 2 bag folder for a folder or a .db3/.mcap file inside one; None: a bare file."""
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            raise MeasuredDataError(f"{cut(path, 160)}: a folder is read as a ROS 2 bag, but it "
                                    "has no metadata.yaml; give the bag's folder or one of its "
                                    "files")
        return path
    if path.suffix.lower() in (".db3", ".mcap") and (path.parent / "metadata.yaml").is_file():
        return path.parent
    if path.suffix.lower() == ".db3":
        raise MeasuredDataError(f"{cut(path, 160)}: a .db3 file is read with the metadata.yaml "
                                "of its ROS 2 bag folder, which is not next to it; give the "
                                "whole bag folder")
    return None


def _messages(rb: Any, path: Path, topic: str, starts: list[int]
              ) -> Iterator[tuple[int, int, Any, int]]:
    """(receive time [ns], header stamp [ns], message, its size [bytes]) of every JointState
    on topic; the stamps [ns] on COMMAND_TOPIC go to `starts`."""
    root = path if path.suffix.lower() == ".bag" else _bag_root(path)
    if root is None:  # a bare MCAP file: its storage reader, types from the default store
        yield from _bare_mcap(path, topic, starts)
        return
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([root], default_typestore=get_typestore(Stores.LATEST)) as reader:
        conns = _pick(path, topic, reader.connections)
        for conn, stamp, raw in reader.messages(connections=conns):
            yield from _row(conn, stamp, reader.deserialize(raw, conn.msgtype), starts, len(raw))


def _bare_mcap(path: Path, topic: str, starts: list[int]
               ) -> Iterator[tuple[int, int, Any, int]]:
    from rosbags.rosbag2.storage_mcap import McapReader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.LATEST)
    reader = McapReader(path)
    reader.open()
    try:
        conns = _pick(path, topic, reader.connections)
        for conn, stamp, raw in reader.messages(conns):
            yield from _row(conn, stamp, store.deserialize_cdr(raw, conn.msgtype), starts,
                            len(raw))
    finally:
        reader.close()


def _row(conn: Any, stamp: int, msg: Any, starts: list[int], size: int
         ) -> Iterator[tuple[int, int, Any, int]]:
    if conn.topic == COMMAND_TOPIC:
        starts.append(_ns(msg.stamp))
    else:
        yield stamp, _ns(msg.header.stamp), _Sample.of(msg), size


class _Sample:
    """What a JointState message gives, kept compact while a bag is read (a deserialized
    message costs some 2 kB): its joint names (one shared tuple per name list) and owned
    float arrays of position, velocity, effort."""

    __slots__ = ("effort", "name", "position", "velocity")
    _names: ClassVar[dict[tuple[str, ...], tuple[str, ...]]] = {}

    @classmethod
    def of(cls, msg: Any) -> _Sample:
        sample = cls()
        key = tuple(msg.name)
        sample.name = cls._names.setdefault(key, key) if len(cls._names) < 64 else key
        for attr in ("position", "velocity", "effort"):
            setattr(sample, attr, np.array(getattr(msg, attr), dtype=float))
        return sample


def _pick(path: Path, topic: str, connections: list[Any]) -> list[Any]:
    """The connections of `topic` (JointState) and of COMMAND_TOPIC (Header), checked."""
    conns = [c for c in connections if c.topic == topic]
    if not conns:
        topics = {c.topic: c.msgtype for c in connections}
        have = ", ".join(f"{t} ({m})" for t, m in sorted(topics.items())) or "none"
        raise MeasuredDataError(f"{cut(path, 160)}: the bag has no topic '{cut(topic)}'; its "
                                f"topics are: {cut(have, 240)}. Set measurement.topic in the "
                                "config to the JointState topic.")
    wrong = sorted({c.msgtype for c in conns if c.msgtype != JOINT_STATE})
    if wrong:
        raise MeasuredDataError(f"{cut(path, 160)}: topic '{cut(topic)}' carries "
                                f"{cut(wrong[0])}, not {JOINT_STATE}; set measurement.topic to a "
                                "JointState topic")
    return conns + [c for c in connections if c.topic == COMMAND_TOPIC and c.msgtype == HEADER]


def _ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _assemble(path: str, topic: str, rows: list[tuple[int, int, Any]], names: tuple[str, ...]
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    if not rows:
        raise MeasuredDataError(f"{cut(path, 160)}: topic '{cut(topic)}' has no messages")
    seen: set[str] = set()
    cols: dict[tuple[str, ...], list[int] | None] = {}
    kept = []
    for row in rows:
        key = tuple(row[2].name)
        if key not in cols:
            seen.update(key)
            cols[key] = [key.index(n) for n in names] if set(names) <= set(key) else None
        if cols[key] is not None:
            kept.append((row, cols[key]))
    if not kept:
        missing = [n for n in names if n not in seen]
        raise MeasuredDataError(
            f"{cut(path, 160)}: the model's joint '{missing[0]}' is in no message on "
            f"'{cut(topic)}' (missing: {', '.join(missing)}); the bag has joints "
            f"{cut(sorted(seen), 240)}. Joint names must be those of the URDF: {', '.join(names)}.")
    use_stamps = any(r[1] for r, _ in kept)
    t = np.array([(r[1] if use_stamps else r[0]) for r, _ in kept], dtype=np.int64)
    order = np.argsort(t, kind="stable")

    def field(attr: str) -> np.ndarray | None:
        values = [np.asarray(getattr(r[2], attr), dtype=float) for r, _ in kept]
        if any(len(a) != len(r[2].name) for a, (r, _) in zip(values, kept)):
            return None
        return np.array([a[c] for a, (_, c) in zip(values, kept)])[order]

    q = field("position")
    if q is None:
        raise MeasuredDataError(f"{cut(path, 160)}: some JointState messages on '{cut(topic)}' "
                                "have no position for every joint they name")
    return t[order] * 1e-9, q, field("velocity"), field("effort")


# ---- writing -----------------------------------------------------------------------------

def write_bag(path: str | Path, t: np.ndarray, q: np.ndarray, joint_names: Sequence[str],
              v: np.ndarray | None = None, u: np.ndarray | None = None,
              storage: Storage = "ros1", topic: str = "/joint_states",
              command_t0: float | None = None, compress: bool = False) -> Path:
    """Write JointState messages (header stamp = receive time = t [s]) as a ROS 1 .bag file or
    a ROS 2 bag folder (`storage` sqlite3 or mcap); returns the path. command_t0 [s]: also a
    std_msgs/msg/Header on COMMAND_TOPIC stamped with it. compress: bz2 chunks (ROS 1),
    zstd chunks (MCAP) or messages (sqlite3). Replaces `path` whole: the bag is written next
    to it and moved into place."""
    rb = _rosbags()
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    store = get_typestore(Stores.ROS1_NOETIC if storage == "ros1" else Stores.LATEST)
    JointState = store.types[JOINT_STATE]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    ns = np.round(np.asarray(t, dtype=float) * 1e9).astype(np.int64)
    if (ns <= 0).any():
        raise MeasuredDataError("a bag needs positive time stamps; shift t (e.g. to Unix time)")
    empty = np.zeros(0)
    _replaceable(path)
    tmp = Path(tempfile.mkdtemp(prefix=".tmp-", dir=path.parent))
    out = tmp / path.name
    try:
        if storage == "ros1":
            writer: Any = rb.rosbag1.Writer(out)
            if compress:
                writer.set_compression(rb.rosbag1.Writer.CompressionFormat.BZ2)
        else:
            plugin = rb.rosbag2.StoragePlugin.MCAP if storage == "mcap" else (
                rb.rosbag2.StoragePlugin.SQLITE3)
            writer = rb.rosbag2.Writer(out, version=9, storage_plugin=plugin)
            if compress:  # keeps the .db3 / .mcap file (not a .zstd of it)
                mode = rb.rosbag2.CompressionMode
                writer.set_compression(mode.STORAGE if storage == "mcap" else mode.MESSAGE,
                                       rb.rosbag2.CompressionFormat.ZSTD)
        def header(k: int, stamp: int) -> Any:
            sec, nsec = divmod(int(stamp), 1_000_000_000)
            time = Time(sec=sec, nanosec=nsec)
            return (Header(seq=k, stamp=time, frame_id="") if storage == "ros1" else
                    Header(stamp=time, frame_id=""))

        with writer:
            serialize = store.serialize_ros1 if storage == "ros1" else store.serialize_cdr
            if command_t0 is not None:
                start = int(round(command_t0 * 1e9))
                c0 = writer.add_connection(COMMAND_TOPIC, HEADER, typestore=store)
                writer.write(c0, start, serialize(header(0, start), HEADER))
            conn = writer.add_connection(topic, JOINT_STATE, typestore=store)
            for k, stamp in enumerate(ns):
                msg = JointState(header=header(k, stamp), name=list(joint_names),
                                 position=np.asarray(q[k], dtype=np.float64),
                                 velocity=empty if v is None else np.asarray(v[k], np.float64),
                                 effort=empty if u is None else np.asarray(u[k], np.float64))
                writer.write(conn, int(stamp), serialize(msg, JOINT_STATE))
        if os.path.isdir(path) and not os.path.islink(path):
            shutil.rmtree(path)  # a bag folder (`_replaceable`), rmtree never follows links
        os.replace(out, path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return path


#: What a ROS 2 bag folder holds; any other file in a folder at the bag's path stays.
_BAG_FILES = (".yaml", ".db3", ".mcap", ".db3-shm", ".db3-wal", ".zstd")


def _replaceable(path: Path) -> None:
    """Refuse to replace what a bag writer did not make: a link at path (never followed)
    or a folder that is not a ROS 2 bag (metadata.yaml and bag files only)."""
    from ilc_pin.safe_fs import refuse_link, shown

    refuse_link(path, "write the bag")
    if not path.is_dir():
        return
    entries = list(path.iterdir())
    if not (path / "metadata.yaml").is_file() or any(
            e.is_symlink() or not e.is_file() or not e.name.endswith(_BAG_FILES)
            for e in entries):
        raise MeasuredDataError(f"{shown(path)} is a folder that is not a ROS 2 bag (no "
                                "metadata.yaml, or other files in it); a bag replaces only a "
                                "bag folder: give another path")
