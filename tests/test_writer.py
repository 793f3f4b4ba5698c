"""Background durable writes: every file lands whole at its name by close(), in the order
written, and failures are not lost."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from ilc_pin.store.writer import Writer


def test_every_file_is_at_its_name_by_close_with_no_temporary_left(tmp_path: Path) -> None:
    with Writer() as w:
        for i in range(40):
            w.write(tmp_path / "sub" / f"f{i}.bin", lambda f, i=i: f.write(bytes([i]) * 999),
                    ".bin")
    names = sorted(p.name for p in (tmp_path / "sub").iterdir())
    assert names == sorted(f"f{i}.bin" for i in range(40))
    assert all((tmp_path / "sub" / f"f{i}.bin").read_bytes() == bytes([i]) * 999
               for i in range(40))


def test_the_last_write_of_a_path_wins(tmp_path: Path) -> None:
    path = tmp_path / "summary.json"
    with Writer(threads=8) as w:
        for i in range(200):
            w.write(path, lambda f, i=i: f.write(str(i).encode()), ".json")
    assert path.read_text() == "199"


def test_renames_follow_the_order_of_writes(tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    renamed: list[str] = []
    replace = os.replace

    def spy(src: str, dst: Path) -> None:
        renamed.append(Path(dst).name)
        replace(src, dst)

    monkeypatch.setattr(os, "replace", spy)
    with Writer(threads=8) as w:
        for i in range(60):
            w.write(tmp_path / f"{i:02d}", lambda f: f.write(b"x" * 5000), "")
    assert renamed == [f"{i:02d}" for i in range(60)]


def test_an_error_while_writing_is_raised_at_once_and_leaves_nothing(tmp_path: Path) -> None:
    def broken(f: object) -> None:
        raise ValueError("cannot serialise")

    with Writer() as w, pytest.raises(ValueError, match="cannot serialise"):
        w.write(tmp_path / "a.npz", broken, ".npz")
    assert list(tmp_path.iterdir()) == []


def test_a_failed_commit_is_raised_by_close(tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    def full(src: str, dst: Path) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", full)
    w = Writer()
    w.write(tmp_path / "a", lambda f: f.write(b"x"), "")
    with pytest.raises(OSError, match="No space"):
        w.close()
    assert list(tmp_path.iterdir()) == []
