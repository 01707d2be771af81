"""Atomic writes: the old file or the new one, never a part, and no temporary file left behind."""

from __future__ import annotations

import subprocess
import sys

import pytest

from grader.fileio import atomic_open, atomic_write, one_at_a_time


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


def test_one_at_a_time_makes_another_process_wait_and_goes_with_the_holder(tmp_path):
    lock = tmp_path / "key.lock"
    probe = ("import fcntl, sys; fh = open(sys.argv[1], 'ab')\n"
             "try:\n    fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB); print('free')\n"
             "except BlockingIOError:\n    print('held')\n")

    def other() -> str:
        return subprocess.run([sys.executable, "-c", probe, str(lock)], capture_output=True, text=True, timeout=60).stdout.strip()

    with one_at_a_time(lock) as held:
        assert held is True
        assert other() == "held"
    assert other() == "free"  # released when the block ends


def test_one_at_a_time_runs_the_block_unlocked_where_no_lock_can_be_taken(tmp_path):
    with one_at_a_time(tmp_path / "no" / "such" / "folder" / "key.lock") as held:
        assert held is False


def test_one_at_a_time_gives_up_waiting_for_a_holder_that_does_not_let_go(tmp_path):
    """A holder that stops (a stopped CLI, a hung driver) costs the others ``wait_s``, then they
    do the work unlocked, as with no lock at all."""
    lock = tmp_path / "key.lock"
    hold = ("import fcntl, sys, time; fh = open(sys.argv[1], 'ab'); fcntl.flock(fh.fileno(), fcntl.LOCK_EX)\n"
            "print('locked', flush=True); time.sleep(30)\n")
    holder = subprocess.Popen([sys.executable, "-c", hold, str(lock)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        with one_at_a_time(lock, wait_s=0.3) as held:
            assert held is False
    finally:
        holder.kill()
        holder.wait(10)
    with one_at_a_time(lock, wait_s=0.3) as held:  # the holder gone, its lock went with it
        assert held is True
