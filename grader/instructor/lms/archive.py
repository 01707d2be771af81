"""Reading a class's files: a ZIP (a download, or a ZIP a student submitted) or a folder.

Nothing is extracted and nothing is read up front: a source is listed (names and the sizes it
declares), and a file's bytes are read only when choosing an entry's shader asks for them
(:mod:`.pick`). A PDF, a video or a screenshot beside the shader is never read into memory,
whatever its size or the size of the class. The limits count where the reading happens: one
candidate file is read up to :data:`MAX_MEMBER_BYTES` (more is "over 4 MiB", whatever a ZIP's
header claims), and choosing one entry's file reads at most :data:`MAX_ENTRY_BYTES` (a ZIP the
student submitted and what is inside it included). A source lists at most :data:`MAX_MEMBERS`
files. A file that could not be read (over its cap, damaged, encrypted) is said once in the
source's ``skipped`` list and counts as not submitted.

Names with ``..``, absolute paths or symbolic links are skipped and reported. A name that is not
UTF-8 is made text that every output can hold: ZIP members without ZIP's UTF-8 flag (Japanese
Windows' "Send to compressed folder" writes cp932) are read as UTF-8 or cp932 where that gives
clean text, else as cp437 (the ZIP default); a file name on disk that is not UTF-8 (such a ZIP
unpacked by a tool that keeps the bytes) is decoded as cp932 where that is clean, else shown
with its bytes escaped (``\\xff``). Operating-system clutter is dropped (``__MACOSX/`` and
``._name`` AppleDouble files that macOS's "Compress" adds, ``.DS_Store``, ``Thumbs.db``,
``desktop.ini``), and a download that was unpacked and zipped again sits inside one wrapper
folder, which is taken off.
"""

from __future__ import annotations

import io
import os
import re
import stat
import unicodedata
import zipfile
import zlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path, PurePosixPath
from typing import IO

MiB = 1024 * 1024
MAX_MEMBERS = 20_000
MAX_MEMBER_BYTES = 4 * MiB  # read at most this much of one file (the grader's own limit is smaller)
MAX_ENTRY_BYTES = 64 * MiB  # choosing one entry's file reads at most this much (plus the file that crossed it)
HEAD_BYTES = 64 * 1024  # what choosing looks at in a file it may not take (pick._looks_like_glsl)
JUNK_NAMES = {".ds_store", "thumbs.db", "desktop.ini"}
UTF8_FLAG = 0x800  # general purpose bit 11, "language encoding flag" (PKWARE APPNOTE.TXT 4.4.4)
READ_ERRORS = (zipfile.BadZipFile, NotImplementedError, RuntimeError, OSError, EOFError, zlib.error)
_SURROGATE = re.compile("[\udc80-\udcff]")  # the bytes of a name that is not UTF-8, as Python keeps them


class SourceError(ValueError):
    """The input cannot be read as a class (not a ZIP, not a folder, too many files)."""


class Member:
    """One file of a source, read only when asked: its size as the source declares it and how to
    open it. A failed read says why once in ``skipped`` (the source's list) and gives None."""

    __slots__ = ("_failed", "_opener", "_over", "_skipped", "path", "size")

    def __init__(self, path: str, size: int, opener: Callable[[], IO[bytes]], skipped: list[str] | None = None,
                 *, over: str = "over {mib} MiB uncompressed") -> None:
        self.path, self.size, self._opener = path, size, opener
        self._skipped, self._over, self._failed = skipped, over, False

    @classmethod
    def of(cls, data: bytes, path: str = "") -> Member:
        """A file already in memory (a test's bytes, an empty folder)."""
        return cls(path, len(data), lambda: io.BytesIO(data))

    def head(self, n: int = HEAD_BYTES) -> bytes:
        """The first ``n`` bytes; b"" when the file cannot be read."""
        try:
            with self._opener() as fh:
                return fh.read(n)
        except READ_ERRORS:
            return b""

    def read(self, limit: int = MAX_MEMBER_BYTES) -> bytes | None:
        """Every byte, or None when there are more than ``limit`` or the file cannot be read."""
        try:
            with self._opener() as fh:
                data = fh.read(limit + 1)  # bounded whatever the header claims
        except READ_ERRORS as exc:  # encrypted, an odd method, a bad CRC, a damaged stream
            self._fail(f"unreadable ({exc})")
            return None
        if len(data) > limit:
            self._fail(self._over.format(mib=limit // MiB))
            return None
        return data

    def _fail(self, why: str) -> None:
        if self._skipped is not None and not self._failed:
            self._skipped.append(f"{self.path}: {why}")
        self._failed = True


Files = list[tuple[str, Member]]  # (posix path inside the source, the file); a folder ends in "/"
FOLDER = Member.of(b"")


def is_junk(name: str) -> bool:
    """Operating-system clutter: macOS resource forks and folder metadata, Windows thumbnails."""
    parts = [p for p in name.split("/") if p]
    if not parts:
        return False
    base = parts[-1]
    return "__MACOSX" in parts or base.lower() in JUNK_NAMES or base.startswith("._")


def _safe(name: str) -> bool:
    p = PurePosixPath(name.replace("\\", "/"))
    return not (p.is_absolute() or ".." in p.parts or re.match(r"^[A-Za-z]:", name))


def _clean(raw: bytes, codec: str) -> str | None:
    """``raw`` decoded with ``codec`` when that gives clean text: no control, private-use or
    unassigned characters (cp932 decodes any byte it lacks into the private-use area)."""
    try:
        text = raw.decode(codec)
    except UnicodeDecodeError:
        return None
    return None if any(unicodedata.category(ch)[0] == "C" for ch in text) else text


def member_name(info: zipfile.ZipInfo) -> str:
    """A member's name as its writer meant it. Without the UTF-8 flag the name is bytes in the
    writer's code page, which :mod:`zipfile` reads as cp437: taken as UTF-8 (tools that write it
    without the flag) or cp932 (Japanese Windows) where that is clean, else left as cp437. Read
    as cp437, a cp932 name could even break in two: "ソ" is 0x83 0x5C, and 0x5C is a backslash."""
    if info.flag_bits & UTF8_FLAG or info.filename.isascii():
        return info.filename
    raw = info.filename.encode("cp437")
    return _clean(raw, "utf-8") or _clean(raw, "cp932") or info.filename


def shown(name: str) -> str:
    """A file name from the operating system as text every output can write: each part that is
    not UTF-8 (Python keeps its bytes as surrogates) decoded as cp932 where that is clean, else
    its bytes escaped (``\\xff``)."""
    if not _SURROGATE.search(name):
        return name
    parts = []
    for part in name.split("/"):
        if _SURROGATE.search(part):
            raw = os.fsencode(part)
            part = _clean(raw, "cp932") or raw.decode("utf-8", errors="backslashreplace")
        parts.append(part)
    return "/".join(parts)


def read_zip(zf: zipfile.ZipFile, label: str) -> tuple[Files, list[str]]:
    """Every safe member of ``zf``, to be read while ``zf`` is open, and what was skipped with the reason."""
    files: Files = []
    skipped: list[str] = []
    infos = zf.infolist()
    if len(infos) > MAX_MEMBERS:
        raise SourceError(f"{label} has {len(infos):,} entries; at most {MAX_MEMBERS:,} are read")
    for info in infos:
        shown_name = member_name(info)
        name = shown_name.replace("\\", "/")
        if info.is_dir():  # kept: an empty student folder still is a submission
            if _safe(name):
                files.append((name, FOLDER))
            continue
        if stat.S_ISLNK(info.external_attr >> 16):
            skipped.append(f"{shown_name}: symbolic link")
            continue
        if not _safe(shown_name):
            skipped.append(f"{shown_name}: unsafe path")
            continue
        files.append((name, Member(shown_name, info.file_size, lambda info=info: zf.open(info), skipped)))
    return files, skipped


def read_zip_bytes(data: bytes, label: str) -> tuple[Files, list[str]]:
    """A ZIP held in memory (one a student submitted); raises :class:`SourceError` when it is none."""
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))  # left open: its members are read as they are chosen
    except zipfile.BadZipFile as exc:
        raise SourceError(f"{label} is not a readable ZIP ({exc})") from None
    return read_zip(zf, label)


def read_folder(root: Path) -> tuple[Files, list[str]]:
    files: Files = []
    skipped: list[str] = []
    for path in sorted(root.rglob("*")):
        rel = shown(path.relative_to(root).as_posix())
        if path.is_symlink():
            skipped.append(f"{rel}: symbolic link")
            continue
        if path.is_file():
            files.append((rel, Member(rel, path.stat().st_size, lambda path=path: path.open("rb"), skipped,
                                      over="over {mib} MiB")))
        elif path.is_dir() and not any(path.iterdir()):
            files.append((rel + "/", FOLDER))  # an empty student folder still is a submission
    return files, skipped


@contextmanager
def open_source(source: Path) -> Iterator[tuple[Files, list[str]]]:
    """The files of a ZIP or a folder, clutter dropped, readable until the block ends, and what
    was skipped; a clear :class:`SourceError` for anything else."""
    if source.is_dir():
        files, skipped = read_folder(source)
        yield drop_junk(files, skipped), skipped
        return
    if not source.is_file():
        raise SourceError(f"{source} does not exist")
    if not zipfile.is_zipfile(source):
        raise SourceError(f"{source} is not a ZIP file or a folder (give Moodle's \"Download all submissions\" "
                          "ZIP, the folder it unpacks to, or a folder of shader files)")
    try:
        zf = zipfile.ZipFile(source)
    except zipfile.BadZipFile as exc:
        raise SourceError(f"{source} is a damaged ZIP file ({exc})") from None
    with zf:
        files, skipped = read_zip(zf, source.name)
        yield drop_junk(files, skipped), skipped


def drop_junk(files: Files, skipped: list[str] | None = None) -> Files:
    kept = [(n, d) for n, d in files if not is_junk(n)]
    if skipped is not None and len(kept) < len(files):
        skipped.append(f"{len(files) - len(kept)} macOS/Windows metadata entries (__MACOSX/, ._*, .DS_Store, Thumbs.db) ignored")
    return kept


def unwrap(files: Files, is_entry: Callable[[str], bool]) -> Files:
    """Take off wrapper folders: a download unpacked and zipped again sits inside one folder
    (or several nested) whose name is not an entry's."""
    while files:
        tops = {f.split("/", 1)[0] for f, _ in files}
        if len(tops) != 1:
            break
        top = next(iter(tops))
        if is_entry(top) or not all("/" in f for f, _ in files):
            break
        wrapper = top + "/"
        inner = [(f[len(wrapper):], d) for f, d in files if f != wrapper]
        if not inner:
            break
        files = inner
    # a folder that holds files is not an empty submission
    parents = {"/".join(parts[:i]) + "/" for parts in (f.rstrip("/").split("/") for f, _ in files)
               for i in range(1, len(parts))}
    return [(f, d) for f, d in files if not (f.endswith("/") and f in parents)]
