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
