"""Measured trials in (ilc_pin/measured.py, ilc_pin/rosbag.py) and out (ilc_pin/logwriters.py):
CSV, NPZ and ROS bags written by rosbags' own writers read back the same trial; every bad
file is a MeasuredDataError with a message that says what to fix, never a traceback."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ilc_pin.errors import IlcError, MeasuredDataError
from ilc_pin.io.logwriters import write_bag, write_csv, write_log, write_npz
from ilc_pin.io.measured import MeasuredLog, file_digest, read_measured
from ilc_pin.io.recording import record
from measured_helpers import NAMES, ROOT, planar_trial

EPOCH = 1_765_800_000.0  # log times as a ROS clock gives them


@pytest.fixture(scope="module")
def log() -> MeasuredLog:
    return record(planar_trial(), NAMES, velocity=True, effort=True, t0=EPOCH, seed=1)


def same(a: MeasuredLog, b: MeasuredLog, t_tol: float, x_tol: float) -> None:
    assert a.joint_names == b.joint_names
    assert np.abs(a.t - b.t).max() <= t_tol
    for x, y in ((a.q, b.q), (a.v, b.v), (a.u, b.u)):
        assert (x is None) == (y is None)
        if x is not None:
            assert (np.abs(x - y) <= x_tol * np.maximum(1.0, np.abs(y))).all()  # 10 digits


def csv_text(header: str, rows: list[list[object]]) -> str:
    return header + "\n" + "\n".join(",".join(str(x) for x in r) for r in rows) + "\n"


def test_a_csv_log_reads_back_what_was_written(log, tmp_path):
    back = read_measured(write_csv(tmp_path / "trial.csv", log), NAMES)
    same(back, log, 1e-9, 1e-9)
    assert back.command_t0 == log.command_t0 and back.source.endswith("trial.csv")


def test_a_csv_from_a_spreadsheet_with_a_byte_order_mark_and_crlf_lines_is_read(tmp_path):
    path = tmp_path / "excel.csv"
    path.write_bytes(b"\xef\xbb\xbft,q_joint2,q_joint1\r\n0,1,2\r\n0.5, 3 , 4\r\n")
    back = read_measured(path, NAMES)
    assert np.array_equal(back.t, [0.0, 0.5]) and np.array_equal(back.q, [[2, 1], [4, 3]])


def test_an_npz_log_reads_back_exactly(log, tmp_path):
    back = read_measured(write_npz(tmp_path / "trial.npz", log), NAMES)
    same(back, log, 0.0, 0.0)
    assert back.command_t0 == log.command_t0


@pytest.mark.parametrize("storage,name,open_as", [
    ("ros1", "trial.bag", "trial.bag"),
    ("sqlite3", "trial_db3", "trial_db3"),
    ("sqlite3", "trial_db3", "trial_db3/trial_db3.db3"),
    ("mcap", "trial_mcap", "trial_mcap"),
    ("mcap", "trial_mcap", "trial_mcap/trial_mcap.mcap"),
])
def test_a_bag_written_with_rosbags_reads_back_the_same_trial_as_its_csv(
        log, tmp_path, storage, name, open_as):
    write_bag(tmp_path / name, log, storage)
    from_bag = read_measured(tmp_path / open_as, NAMES)
    from_csv = read_measured(write_csv(tmp_path / "trial.csv", log), NAMES)
    same(from_bag, from_csv, 5e-7, 1e-9)  # stamps in ns; an epoch time's double: 2.4e-7 s
    assert from_bag.command_t0 == pytest.approx(log.command_t0, abs=5e-7)  # a Header message


@pytest.mark.parametrize("storage", ["ros1", "sqlite3", "mcap"])
def test_a_compressed_bag_reads_back_the_same_trial(log, tmp_path, storage):
    path = write_bag(tmp_path / ("c.bag" if storage == "ros1" else "c"), log, storage,
                     compress=True)
    same(read_measured(path, NAMES), log, 5e-7, 0.0)


def test_a_bare_mcap_file_without_its_metadata_is_read(log, tmp_path):
    write_bag(tmp_path / "bag", log, "mcap")
    bare = tmp_path / "robot.mcap"
    shutil.copy(tmp_path / "bag" / "bag.mcap", bare)
    back = read_measured(bare, NAMES)
    same(back, log, 5e-7, 0.0)
    assert back.command_t0 == pytest.approx(log.command_t0, abs=5e-7)


def test_joint_names_map_to_the_models_order_and_extra_joints_are_ignored(log, tmp_path):
    shuffled = MeasuredLog(log.t, np.column_stack([log.q[:, 1], 7.0 + 0 * log.t, log.q[:, 0]]),
                           None, None, ("joint2", "gripper", "joint1"), "x")
    for path in (write_csv(tmp_path / "s.csv", shuffled), write_npz(tmp_path / "s.npz", shuffled),
                 write_bag(tmp_path / "s.bag", shuffled)):
        back = read_measured(path, NAMES)
        assert back.joint_names == NAMES
        assert np.abs(back.q - log.q).max() <= 1e-9


def test_an_npz_without_joint_names_is_taken_in_the_models_order(log, tmp_path):
    np.savez(tmp_path / "plain.npz", t=log.t, q=log.q)
    assert np.array_equal(read_measured(tmp_path / "plain.npz", NAMES).q, log.q)


def test_a_bag_with_zero_header_stamps_uses_the_receive_times(tmp_path):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.LATEST)
    JointState, Header, Time = (store.types[k] for k in (
        "sensor_msgs/msg/JointState", "std_msgs/msg/Header", "builtin_interfaces/msg/Time"))
    with Writer(tmp_path / "bag", version=9) as w:
        c = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=store)
        for k in range(5):
            msg = JointState(header=Header(stamp=Time(sec=0, nanosec=0), frame_id=""),
                             name=list(NAMES), position=np.array([k, -k], float),
                             velocity=np.zeros(0), effort=np.zeros(0))
            w.write(c, 10**9 + k * 2_000_000, store.serialize_cdr(msg, msg.__msgtype__))
    back = read_measured(tmp_path / "bag", NAMES)
    assert np.allclose(back.t, 1.0 + 0.002 * np.arange(5), atol=1e-12)
    assert back.v is None and back.u is None


def test_the_digest_identifies_a_file_or_a_bag_folder(log, tmp_path):
    a = write_csv(tmp_path / "a.csv", log)
    shutil.copy(a, tmp_path / "b.csv")
    assert file_digest(a) == file_digest(tmp_path / "b.csv")
    write_bag(tmp_path / "bag", log, "sqlite3")
    before = file_digest(tmp_path / "bag")
    with open(tmp_path / "bag" / "metadata.yaml", "a") as f:
        f.write("\n")
    assert file_digest(tmp_path / "bag") != before != file_digest(a)
    assert file_digest(tmp_path / "bag" / "bag.db3") == file_digest(tmp_path / "bag")


# ---- bad input ---------------------------------------------------------------------------

BAD_CSV = {
    "unknown column": ("t,q_joint1,q_joint2,torque", [[0, 1, 2, 3], [1, 1, 2, 3]],
                       "column 'torque' is not t, q_<joint>"),
    "no time column": ("time,q_joint1,q_joint2", [[0, 1, 2], [1, 1, 2]], "no 't' column"),
    "missing joint": ("t,q_joint1,q_elbow", [[0, 1, 2], [1, 1, 2]],
                      "no column q_joint2 for the model's joint 'joint2'"),
    "missing velocity": ("t,q_joint1,q_joint2,v_joint1", [[0, 1, 2, 3], [1, 1, 2, 3]],
                         "no column v_joint2"),
    "short row": ("t,q_joint1,q_joint2", [[0, 1, 2], [1, 1]], "cannot read it as CSV"),
    "text": ("t,q_joint1,q_joint2", [[0, 1, 2], [1, "abc", 2]], "cannot read it as CSV"),
    "NaN sample": ("t,q_joint1,q_joint2", [[0, 1, 2], [0.5, "nan", 2], [1, 1, 2]],
                   r"sample 1 \(t = 0.5 s\) of 'q_joint1' is nan"),
    "non-monotone": ("t,q_joint1,q_joint2", [[0, 1, 2], [0.2, 1, 2], [0.1, 1, 2]],
                     "timestamps are not strictly increasing at sample 2"),
    "repeated stamp": ("t,q_joint1,q_joint2", [[0, 1, 2], [0, 1, 2]],
                       "not strictly increasing at sample 1"),
    "one sample": ("t,q_joint1,q_joint2", [[0, 1, 2]], "at least 2 samples"),
    "no rows": ("t,q_joint1,q_joint2", [], "no sample rows"),
    "repeated column": ("t,q_joint1,q_joint2,q_joint1", [[0, 1, 2, 3]], "repeated column"),
}


@pytest.mark.parametrize("case", sorted(BAD_CSV))
def test_a_bad_csv_is_a_one_paragraph_error_that_says_what_is_wrong(tmp_path, case):
    header, rows, message = BAD_CSV[case]
    path = tmp_path / "bad.csv"
    path.write_text(csv_text(header, rows))
    with pytest.raises(MeasuredDataError, match=message) as err:
        read_measured(path, NAMES)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_a_bad_npz_is_an_error_naming_the_problem(log, tmp_path):
    cases = {
        "keys": ({"time": log.t, "q": log.q}, "it has \\['q', 'time'\\]"),
        "shape": ({"t": log.t, "q": log.q[:-1]}, r"'q' has shape \(\d+, 2\), expected"),
        "1-D q": ({"t": log.t, "q": log.q[:, 0]}, "must be 2-D"),
        "missing joint": ({"t": log.t, "q": log.q, "joint_names": np.array(["joint1", "x"])},
                          "the model's joint 'joint2' is not in the log"),
        "names type": ({"t": log.t, "q": log.q, "joint_names": np.array([1, 2])},
                       "'joint_names' must be 2 strings"),
        "v shape": ({"t": log.t, "q": log.q, "v": log.q[:, :1]}, "'v' has shape"),
        "strings": ({"t": log.t.astype(str), "q": log.q}, "'t' must hold numbers"),
    }
    for name, (arrays, message) in cases.items():
        path = tmp_path / f"{name}.npz"
        np.savez(path, **arrays)
        with pytest.raises(MeasuredDataError, match=message):
            read_measured(path, NAMES)
    pickled = tmp_path / "object.npz"
    np.savez(pickled, t=log.t, q=log.q, joint_names=np.array(list(NAMES), dtype=object))
    with pytest.raises(MeasuredDataError, match="cannot read it as NPZ"):
        read_measured(pickled, NAMES)  # loaded with allow_pickle=False
    (tmp_path / "garbage.npz").write_bytes(b"not a zip file")
    with pytest.raises(MeasuredDataError, match="cannot read it as NPZ"):
        read_measured(tmp_path / "garbage.npz", NAMES)


def test_a_bag_without_the_topic_lists_the_topics_it_has(log, tmp_path):
    write_bag(tmp_path / "bag", log, "mcap", topic="/robot/joint_states")
    with pytest.raises(MeasuredDataError, match=r"no topic '/joint_states'; its topics are: "
                       r"/ilc_pin/command_start \(std_msgs/msg/Header\), "
                       r"/robot/joint_states \(sensor_msgs/msg/JointState\)"):
        read_measured(tmp_path / "bag", NAMES)
    assert read_measured(tmp_path / "bag", NAMES, topic="/robot/joint_states").q.shape[1] == 2


def test_a_bag_missing_a_joint_names_it(log, tmp_path):
    other = MeasuredLog(log.t, log.q, None, None, ("joint1", "wrist"), "x")
    write_bag(tmp_path / "b.bag", other)
    with pytest.raises(MeasuredDataError, match="joint 'joint2' is in no message"):
        read_measured(tmp_path / "b.bag", NAMES)


def test_a_corrupt_bag_and_a_folder_without_metadata_are_errors(tmp_path):
    (tmp_path / "bad.bag").write_bytes(b"#ROSBAG V2.0\nnonsense")
    with pytest.raises(MeasuredDataError, match="not a readable ROS bag"):
        read_measured(tmp_path / "bad.bag", NAMES)
    (tmp_path / "folder").mkdir()
    with pytest.raises(MeasuredDataError, match="no metadata.yaml"):
        read_measured(tmp_path / "folder", NAMES)
    (tmp_path / "lone.db3").write_bytes(b"")
    with pytest.raises(MeasuredDataError, match="give the whole bag folder"):
        read_measured(tmp_path / "lone.db3", NAMES)


def test_an_unknown_file_type_lists_the_supported_ones(tmp_path):
    (tmp_path / "trial.xlsx").write_text("x")
    with pytest.raises(MeasuredDataError, match=r"unknown measured file type '\.xlsx'; "
                       r"supported: \.csv.*\.mcap"):
        read_measured(tmp_path / "trial.xlsx", NAMES)
    with pytest.raises(MeasuredDataError, match="not found"):
        read_measured(tmp_path / "absent.csv", NAMES)


def test_without_rosbags_a_bag_is_an_error_naming_the_extra(log, tmp_path):
    path = write_bag(tmp_path / "t.bag", log)
    code = ("import sys; sys.modules['rosbags'] = None\n"
            "from ilc_pin.io.measured import read_measured\n"
            "from ilc_pin.errors import MeasuredDataError\n"
            f"try: read_measured({str(path)!r}, {NAMES!r})\n"
            "except MeasuredDataError as e: print(e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True)
    assert "pip install 'ilc_pin[ros]'" in out.stdout and "Traceback" not in out.stderr


def test_reading_csv_and_npz_does_not_import_rosbags(log, tmp_path):
    path = write_csv(tmp_path / "t.csv", log)
    code = ("import sys; from ilc_pin.io.measured import read_measured\n"
            f"read_measured({str(path)!r}, {NAMES!r}); print('rosbags' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True)
    assert out.stdout.strip() == "False"


def test_write_log_picks_the_format_from_the_extension(log, tmp_path):
    for ext in (".csv", ".npz", ".bag", ".db3", ".mcap"):
        written = write_log(tmp_path / f"x{ext[1:]}{ext}", log)
        same(read_measured(written, NAMES), log, 5e-7, 1e-9)
    with pytest.raises(MeasuredDataError, match="cannot write"):
        write_log(tmp_path / "x.txt", log)


# ---- fuzz: garbage in, MeasuredDataError out ---------------------------------------------

FIXTURE = [HealthCheck.function_scoped_fixture]  # tmp_path is reused: each example rewrites

cells = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                  st.integers(-5, 5).map(str), st.sampled_from(["", "nan", "x", " ", "1e999",
                                                                "--1", "0x10"]))
headers = st.lists(st.sampled_from(["t", "q_joint1", "q_joint2", "v_joint1", "v_joint2",
                                    "u_joint1", "u_joint2", "q_joint3", "x", "", "q_"]),
                   min_size=0, max_size=7)


def accepted(m: MeasuredLog) -> None:
    """What a successful read guarantees."""
    assert m.q.shape == (len(m.t), 2) and np.isfinite(m.q).all()
    assert (np.diff(m.t) > 0).all()


@settings(max_examples=150, deadline=None, suppress_health_check=FIXTURE)
@given(header=headers, rows=st.lists(st.lists(cells, min_size=0, max_size=7), max_size=6),
       comment=st.sampled_from(["", "# command_t0: 0.1\n", "# command_t0: x\n", "#\n"]))
def test_garbage_csv_is_read_or_refused_with_a_measured_data_error(tmp_path, header, rows,
                                                                   comment):
    path = tmp_path / "fuzz.csv"
    path.write_text(comment + ",".join(header) + "\n" + "\n".join(",".join(r) for r in rows))
    try:
        accepted(read_measured(path, NAMES))
    except MeasuredDataError as exc:
        assert "\n" not in str(exc)


arrays = st.one_of(
    st.integers(0, 4).flatmap(lambda m: st.lists(
        st.floats(allow_nan=True, allow_infinity=True), min_size=m, max_size=m).map(np.array)),
    st.tuples(st.integers(0, 4), st.integers(0, 3)).map(lambda s: np.arange(s[0] * s[1],
                                                                            dtype=float)
                                                       .reshape(s)),
    st.just(np.array(["joint1", "joint2"])), st.just(np.array([["a"]])),
    st.just(np.array(0.5)), st.just(np.zeros((3, 2), dtype=np.complex128)),
    st.just(np.array([True, False])))


@settings(max_examples=150, deadline=None, suppress_health_check=FIXTURE)
@given(content=st.dictionaries(st.sampled_from(["t", "q", "v", "u", "joint_names",
                                                "command_t0", "extra"]), arrays, max_size=6))
def test_garbage_npz_is_read_or_refused_with_a_measured_data_error(tmp_path, content):
    path = tmp_path / "fuzz.npz"
    np.savez(path, **content)
    try:
        accepted(read_measured(path, NAMES))
    except MeasuredDataError as exc:
        assert isinstance(exc, IlcError) and "\n" not in str(exc)


@settings(max_examples=60, deadline=None, suppress_health_check=FIXTURE)
@given(data=st.binary(max_size=300), ext=st.sampled_from([".csv", ".npz", ".bag", ".mcap"]))
def test_random_bytes_in_any_format_are_refused_with_a_measured_data_error(tmp_path, data, ext):
    path = tmp_path / f"fuzz{ext}"
    path.write_bytes(data)
    try:
        accepted(read_measured(path, NAMES))
    except MeasuredDataError as exc:
        assert "\n" not in str(exc)


@settings(max_examples=40, deadline=None, suppress_health_check=FIXTURE)
@given(messages=st.lists(st.tuples(
    st.lists(st.sampled_from(["joint1", "joint2", "gripper"]), max_size=4),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
    st.lists(st.floats(-1, 1), max_size=4),
    st.integers(0, 3)), min_size=0, max_size=5),
       zero_stamps=st.booleans(), storage=st.sampled_from(["ros1", "mcap"]))
def test_any_joint_state_content_is_read_or_refused_with_a_measured_data_error(
        tmp_path, messages, zero_stamps, storage):
    """Messages with missing, repeated or extra names, positions of the wrong length, NaN,
    velocities for some messages only, repeated or zero stamps."""
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin, Writer as Writer2
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if storage == "ros1" else Stores.LATEST)
    JointState, Header, Time = (store.types[k] for k in (
        "sensor_msgs/msg/JointState", "std_msgs/msg/Header", "builtin_interfaces/msg/Time"))
    path = tmp_path / f"fuzz{len(list(tmp_path.iterdir()))}{'.bag' if storage == 'ros1' else ''}"
    writer = Writer1(path) if storage == "ros1" else Writer2(
        path, version=9, storage_plugin=StoragePlugin.MCAP)
    serialize = store.serialize_ros1 if storage == "ros1" else store.serialize_cdr
    with writer:
        c = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=store)
        for k, (names, pos, vel, dt) in enumerate(messages):
            stamp = Time(sec=0 if zero_stamps else 100 + dt, nanosec=0)
            header = Header(seq=k, stamp=stamp, frame_id="") if storage == "ros1" else Header(
                stamp=stamp, frame_id="")
            msg = JointState(header=header, name=names, position=np.array(pos, float),
                             velocity=np.array(vel, float), effort=np.zeros(0))
            writer.write(c, 10**9 * (1 + k), serialize(msg, "sensor_msgs/msg/JointState"))
    try:
        accepted(read_measured(path, NAMES))
    except MeasuredDataError as exc:
        assert "\n" not in str(exc)


# ---- not a regular file, size budget, line bounds, absurd values (issue 19) -------------

@pytest.mark.timeout(20)
def test_a_fifo_is_refused_before_it_is_opened_and_nothing_hangs(tmp_path):
    import os

    fifo = tmp_path / "trial.csv"
    os.mkfifo(fifo)  # no writer: open() would block forever
    with pytest.raises(MeasuredDataError, match=r"is a FIFO \(named pipe\), not a regular file"):
        read_measured(fifo, NAMES)


@pytest.mark.timeout(20)
@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom", "/dev/null"])
def test_a_link_to_a_device_is_refused_before_anything_is_read(tmp_path, device):
    link = tmp_path / "trial.csv"
    link.symlink_to(device)
    with pytest.raises(MeasuredDataError, match="is a character device, not a regular file"):
        read_measured(link, NAMES)


def test_a_link_to_a_regular_log_is_read_like_the_log(log, tmp_path):
    real = write_csv(tmp_path / "real.csv", log)
    link = tmp_path / "link.csv"
    link.symlink_to(real)
    same(read_measured(link, NAMES), log, 1e-9, 1e-9)


@pytest.mark.parametrize("ext", [".csv", ".npz", ".bag"])
def test_a_log_beyond_the_size_budget_is_refused_naming_the_flag_and_read_within_it(
        log, tmp_path, ext):
    path = write_log(tmp_path / f"trial{ext}", log)
    small = 0.5 * path.stat().st_size / 1e6 if ext != ".npz" else 1e-4
    with pytest.raises(MeasuredDataError, match="size budget.*--max-log-mb"):
        read_measured(path, NAMES, max_mb=small)
    assert len(read_measured(path, NAMES, max_mb=10).t) == len(log.t)


def test_an_npz_counts_its_unpacked_size_against_the_budget(tmp_path):
    path = tmp_path / "bomb.npz"
    t = np.zeros(2_000_000)
    np.savez_compressed(path, t=t, q=np.zeros((len(t), 2)))  # 48 MB unpacked, ~50 kB packed
    assert path.stat().st_size < 1e6
    with pytest.raises(MeasuredDataError, match=r"the log is 48\.0 MB, more than the size "
                                                r"budget of 10 MB"):
        read_measured(path, NAMES, max_mb=10)


def test_the_size_budget_must_be_positive(log, tmp_path):
    path = write_csv(tmp_path / "trial.csv", log)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(MeasuredDataError, match="--max-log-mb must be a positive size"):
            read_measured(path, NAMES, max_mb=bad)


def test_a_line_longer_than_the_bound_is_refused_at_once(tmp_path):
    from ilc_pin.io.measured import MAX_LINE_CHARS

    path = tmp_path / "one_line.csv"
    path.write_text("t," + ",".join(f"q_j{i}" for i in range(1_000_000)))  # 8 MB, no newline
    with pytest.raises(MeasuredDataError, match=f"line 1 is longer than {MAX_LINE_CHARS}"):
        read_measured(path, NAMES)
    path.write_text("t,q_joint1,q_joint2\n0,1,2\n" + "1," * 40_000 + "\n")
    with pytest.raises(MeasuredDataError, match="line 3 is longer"):
        read_measured(path, NAMES)


def test_a_file_of_nul_bytes_is_a_short_error(tmp_path):
    path = tmp_path / "zeros.csv"
    path.write_bytes(b"\0" * 10_000)
    with pytest.raises(MeasuredDataError) as err:
        read_measured(path, NAMES)
    message = str(err.value)
    assert "NUL bytes" in message and len(message) < 400 and "\0" not in message


@pytest.mark.parametrize("name", ["x" * 5000, "\x01" * 5000])
def test_a_long_column_name_is_echoed_cut(tmp_path, name):
    path = tmp_path / "trial.csv"
    path.write_text(f"t,q_joint1,q_joint2,{name}\n0,1,2,3\n0.1,1,2,3\n")
    with pytest.raises(MeasuredDataError) as err:
        read_measured(path, NAMES)
    assert "(5000 characters)" in str(err.value)
    assert len(str(err.value)) < 600


@pytest.mark.parametrize("column, value, message", [
    ("q_joint1", "1e308", "beyond the largest value a log may hold"),
    ("q_joint1", "-2e6", "beyond the largest value"),
    ("t", "1.7e18", "nanoseconds must be divided by 1e9"),
])
def test_an_absurd_value_is_refused_before_it_overflows_the_resampling(tmp_path, column,
                                                                        value, message):
    rows = [[0.001 * k, 0.1, 0.2] for k in range(200)]
    rows[50][["t", "q_joint1", "q_joint2"].index(column)] = value
    if column == "t":
        rows = [[float(value) + 1e9 * k, 0.1, 0.2] for k in range(200)]
    path = tmp_path / "trial.csv"
    path.write_text(csv_text("t,q_joint1,q_joint2", rows))
    with pytest.raises(MeasuredDataError, match=message):
        read_measured(path, NAMES)


def test_two_different_command_starts_in_a_csv_are_an_error(log, tmp_path):
    path = write_csv(tmp_path / "trial.csv", log)
    path.write_text("# command_t0: 12.5\n" + path.read_text())
    with pytest.raises(MeasuredDataError, match="'command_t0' appears twice with different"):
        read_measured(path, NAMES)
    same_twice = tmp_path / "same.csv"
    same_twice.write_text(f"# command_t0: {log.command_t0!r}\n" + write_csv(
        tmp_path / "again.csv", log).read_text())
    assert read_measured(same_twice, NAMES).command_t0 == log.command_t0


def test_a_damaged_zstd_chunk_of_an_mcap_bag_is_a_one_paragraph_error(log, tmp_path):
    """A real MCAP bag with zstd chunks (rosbags' writer), one chunk's compressed bytes
    overwritten: the reader's ZstdError becomes the bag error."""
    folder = write_bag(tmp_path / "bag", log, "mcap", compress=True)
    mcap = next(folder.glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    frame = data.find(b"\x28\xb5\x2f\xfd")  # the first zstd frame (a chunk's records)
    assert frame > 0
    data[frame + 8:frame + 72] = bytes(range(64))
    mcap.write_bytes(bytes(data))
    with pytest.raises(MeasuredDataError) as err:
        read_measured(folder, NAMES)
    message = str(err.value)
    assert "not a readable ROS bag" in message and "\n" not in message
    assert "Zstandard" in message or "Zstd" in message, message


def test_a_bag_whose_messages_unpack_beyond_the_budget_is_refused(log, tmp_path):
    folder = write_bag(tmp_path / "bag", log, "mcap", compress=True)
    with pytest.raises(MeasuredDataError, match="unpack to more than the size budget"):
        read_measured(folder, NAMES, max_mb=0.05)
