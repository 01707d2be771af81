"""Reading a class's files: a ZIP (a download, or a ZIP a student submitted) or a folder, in memory.

ZIP members are read with per-file, total and count caps; nothing is ever extracted, and names
with ``..``, absolute paths or symbolic links are skipped and reported. Operating-system clutter
is dropped (``__MACOSX/`` and ``._name`` AppleDouble files that macOS's "Compress" adds,
``.DS_Store``, ``Thumbs.db``, ``desktop.ini``), and a download that was unpacked and zipped again
sits inside one wrapper folder, which is taken off.
"""

from __future__ import annotations

import io
import re
import stat
import zipfile
from pathlib import Path, PurePosixPath
from typing import Callable

MAX_MEMBERS = 20_000
MAX_MEMBER_BYTES = 4 * 1024 * 1024  # read at most this much of one file (the grader's own limit is smaller)
MAX_TOTAL_BYTES = 512 * 1024 * 1024
JUNK_NAMES = {".ds_store", "thumbs.db", "desktop.ini"}

Files = list[tuple[str, bytes]]  # (posix path inside the source, bytes); a folder ends in "/" with b""


class SourceError(ValueError):
    """The input cannot be read as a class (not a ZIP, not a folder, too big)."""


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


def read_zip(zf: zipfile.ZipFile, label: str, *, max_total: int = MAX_TOTAL_BYTES) -> tuple[Files, list[str]]:
    """Every safe member of ``zf`` (bytes capped), and what was skipped with the reason."""
    files: Files = []
    skipped: list[str] = []
    total = 0
    infos = zf.infolist()
    if len(infos) > MAX_MEMBERS:
        raise SourceError(f"{label} has {len(infos):,} entries; at most {MAX_MEMBERS:,} are read")
    for info in infos:
        name = info.filename.replace("\\", "/")
        if info.is_dir():  # kept: an empty student folder still is a submission
            if _safe(name):
                files.append((name, b""))
            continue
        if stat.S_ISLNK(info.external_attr >> 16):
            skipped.append(f"{info.filename}: symbolic link")
            continue
        if not _safe(info.filename):
            skipped.append(f"{info.filename}: unsafe path")
            continue
        try:
            with zf.open(info) as fh:
                data = fh.read(MAX_MEMBER_BYTES + 1)  # bounded whatever the header claims
        except (zipfile.BadZipFile, NotImplementedError, RuntimeError, OSError) as exc:  # encrypted, odd method, CRC
            skipped.append(f"{info.filename}: unreadable ({exc})")
            continue
        if len(data) > MAX_MEMBER_BYTES:
            skipped.append(f"{info.filename}: over {MAX_MEMBER_BYTES // (1024 * 1024)} MiB uncompressed")
            continue
        total += len(data)
        if total > max_total:
            raise SourceError(f"{label} unpacks to more than {max_total // (1024 * 1024)} MiB")
        files.append((name, data))
    return files, skipped


def read_zip_bytes(data: bytes, label: str, *, max_total: int = 16 * MAX_MEMBER_BYTES) -> tuple[Files, list[str]]:
    """A ZIP held in memory (one a student submitted); raises :class:`SourceError` when it is none."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            return read_zip(zf, label, max_total=max_total)
    except zipfile.BadZipFile as exc:
        raise SourceError(f"{label} is not a readable ZIP ({exc})") from None


def read_folder(root: Path) -> tuple[Files, list[str]]:
    files: Files = []
    skipped: list[str] = []
    for path in sorted(root.rglob("*")):
        rel = path.relative_to(root).as_posix()
        if path.is_symlink():
            skipped.append(f"{rel}: symbolic link")
            continue
        if path.is_file():
            with path.open("rb") as fh:
                data = fh.read(MAX_MEMBER_BYTES + 1)
            if len(data) > MAX_MEMBER_BYTES:
                skipped.append(f"{rel}: over {MAX_MEMBER_BYTES // (1024 * 1024)} MiB")
                continue
            files.append((rel, data))
        elif path.is_dir() and not any(path.iterdir()):
            files.append((rel + "/", b""))  # an empty student folder still is a submission
    return files, skipped


def read_source(source: Path) -> tuple[Files, list[str]]:
    """The files of a ZIP or a folder, clutter dropped; a clear :class:`SourceError` for anything else."""
    if source.is_dir():
        files, skipped = read_folder(source)
    elif source.is_file():
        if not zipfile.is_zipfile(source):
            raise SourceError(f"{source} is not a ZIP file or a folder (give Moodle's \"Download all submissions\" "
                              "ZIP, the folder it unpacks to, or a folder of shader files)")
        try:
            with zipfile.ZipFile(source) as zf:
                files, skipped = read_zip(zf, source.name)
        except zipfile.BadZipFile as exc:
            raise SourceError(f"{source} is a damaged ZIP file ({exc})") from None
    else:
        raise SourceError(f"{source} does not exist")
    return drop_junk(files, skipped), skipped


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
