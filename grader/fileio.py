"""Atomic file writes: a reader sees the old file or the new one, never a part of one.

A leaf: it imports nothing of ``grader``, so every layer (engine, sandbox, service, instructor,
lab) may use it without bending the one-way flow."""

from __future__ import annotations

import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO


@contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "wb", *, durable: bool = False, **open_kw) -> Iterator[IO]:
    """Open a temporary file beside ``path`` (a name of its own per writer, so concurrent writers
    never share one) and rename it over ``path`` when the block ends without an error. With
    ``durable`` the file is fsynced before the rename and its folder after, so the new content
    survives a power cut. A failed write (a full disk, an exception in the block) leaves ``path``
    as it was and no temporary file behind. ``open_kw`` goes to :func:`open` (``encoding``,
    ``newline``)."""
    path = Path(path)
    tmp = path.with_name(f"{path.name}.{secrets.token_hex(4)}.tmp")
    try:
        with open(tmp, mode, **open_kw) as fh:
            yield fh
            if durable:
                fh.flush()
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    if durable:
        fsync_dir(path.parent)


def atomic_write(path: str | os.PathLike, data: bytes, *, durable: bool = False) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_open`)."""
    with atomic_open(path, "wb", durable=durable) as fh:
        fh.write(data)


def fsync_dir(path: str | os.PathLike) -> None:
    """fsync a folder, so that a rename inside it is on disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def one_at_a_time(path: str | os.PathLike, wait_s: float = 10.0) -> Iterator[bool]:
    """Hold an exclusive advisory lock (``flock``) on ``path`` for the ``with`` block, waiting up
    to ``wait_s`` while another process holds it; yields whether the lock is held.

    For work whose result is a file every process could make alike (a reference render): the
    first makes it, the others wait and then read it, instead of each doing the work at once. The
    lock goes with the process, so one killed while holding it never blocks the others; one that
    holds it and stops (a stopped CLI, a driver that hangs) costs the others ``wait_s``, after
    which they do the work themselves, as they would with no lock: a waiting worker uses no
    CPU, and a pool gives up a worker that uses none for long (its backstop). Where no lock can be
    taken (no ``fcntl``, a read-only or lock-less file system) the block runs unlocked too
    (False): a lock saves work, it never decides a result."""
    fh = _lock_file(path)
    if fh is None:
        yield False
        return
    try:
        yield _flock(fh, wait_s)
    finally:
        fh.close()  # closing the descriptor releases the lock


def _lock_file(path: str | os.PathLike) -> IO | None:
    try:
        import fcntl  # noqa: F401 -- POSIX only
    except ImportError:
        return None
    try:
        return open(path, "ab")  # noqa: SIM115 -- held for the block, closed by the caller
    except OSError:
        return None


def _flock(fh: IO, wait_s: float) -> bool:
    """Take ``fh``'s exclusive lock, polling until ``wait_s`` has passed (False then)."""
    import fcntl
    import time

    deadline = time.monotonic() + wait_s
    delay = 0.01
    while True:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            return True
        except BlockingIOError:
            if time.monotonic() >= deadline:
                return False
            time.sleep(delay)
            delay = min(delay * 2, 0.2)
        except OSError:  # a file system without locks
            return False
