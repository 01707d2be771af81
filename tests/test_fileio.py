"""Atomic writes: the old file or the new one, never a part, and no temporary file left behind."""

from __future__ import annotations

import pytest

from grader.fileio import atomic_open, atomic_write


def test_atomic_write_replaces_whole(tmp_path):
    target = tmp_path / "grades.csv"
    atomic_write(target, b"old")
    atomic_write(target, b"new", durable=True)
    assert target.read_bytes() == b"new"
    with atomic_open(target, "w", encoding="utf-8-sig", newline="") as fh:
        fh.write("a,b\r\n")
    assert target.read_bytes() == b"\xef\xbb\xbfa,b\r\n"
    assert [p.name for p in tmp_path.iterdir()] == ["grades.csv"]


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "report.html"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_open(target) as fh:
            fh.write(b"half of the new")
            raise RuntimeError("disk full")
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["report.html"]
