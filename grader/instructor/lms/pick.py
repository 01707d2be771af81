"""Which of a submission's files is the shader to grade: the same rules for a Moodle entry, a
student's folder and a Gradescope submission.

In order: a file with the assignment's name (``ggsample09.frag``), the same name in other
letter case or with ``.txt`` added (Windows hides extensions), the only shader file
(``.frag``, ``.glsl``, ``.fs``, ``.fsh``), the student file inside a ZIP the student submitted,
the GLSL of a Moodle online-text submission, the only other text file that holds a
``void main(``. A README, notes or a PDF beside the shader never compete with it. When none of
these gives one file, nothing is graded and the problem says why, in words a student can act on
("you submitted a ZIP (work.zip) without ggsample09.frag").

Files are read only as the rules need them: the file a rule takes, the first bytes of a file
that might be a ZIP or hold a shader when no name decides, never a PDF beside
``ggsample09.frag``. One entry's choice reads at most ``MAX_ENTRY_BYTES``
(:mod:`.archive`); a file that cannot be read (over 4 MiB, damaged) counts as not submitted.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import PurePosixPath

from grader.i18n import N_, Text
from grader.instructor.lms.archive import (
    HEAD_BYTES,
    MAX_ENTRY_BYTES,
    Member,
    MiB,
    SourceError,
    drop_junk,
    read_zip_bytes,
)
from grader.instructor.lms.onlinetext import GLSL_MAIN, glsl_from_onlinetext

SHADER_SUFFIXES = (".frag", ".glsl", ".fs", ".fsh")
MAX_ZIP_DEPTH = 2  # a ZIP inside a ZIP inside the submission, no deeper


@dataclass
class Pick:
    chosen: str | None = None  # the file's name inside the submission ("work.zip/ggsample09.frag", "onlinetext.html")
    data: bytes | None = None
    problem: Text | None = None  # why nothing was chosen (a message, rendered in the reader's language)
    notes: list[Text] = field(default_factory=list)


_AGAIN = Pick(problem=Text("again"))  # a file a rule took could not be read: choose again without it


class _TooMuch(Exception):
    """Choosing one entry's file read more than MAX_ENTRY_BYTES."""


@dataclass
class _Reads:
    """What choosing one entry's file has read: heads of files a rule might take, the file it
    takes, a submitted ZIP and what it looks at inside."""

    spent: int = 0

    def _spend(self, n: int) -> None:
        self.spent += n
        if self.spent > MAX_ENTRY_BYTES:
            raise _TooMuch

    def head(self, member: Member, n: int = HEAD_BYTES) -> bytes:
        data = member.head(n)
        self._spend(len(data))
        return data

    def read(self, files: dict[str, Member], name: str) -> bytes | None:
        """The file's bytes; None, and the file taken out of ``files``, when it cannot be read
        (over its cap, damaged): then it counts as not submitted."""
        data = files[name].read()
        if data is None:
            del files[name]
            return None
        self._spend(len(data))
        return data


def _base(name: str) -> str:
    return PurePosixPath(name).name


def _depth(name: str) -> int:
    return name.count("/")


def _is_shader(name: str) -> bool:
    low = _base(name).lower()
    return low.endswith(SHADER_SUFFIXES) or any(low.endswith(s + ".txt") for s in SHADER_SUFFIXES)


def _is_zip(name: str, member: Member, reads: _Reads) -> bool:
    return _base(name).lower().endswith(".zip") or reads.head(member, 4) == b"PK\x03\x04"


def _looks_like_glsl(data: bytes) -> bool:
    if b"\0" in data[:4096]:
        return False
    return bool(GLSL_MAIN.search(data[:HEAD_BYTES].decode("utf-8", errors="replace")))


def _first(names: list[str]) -> str:
    return sorted(names, key=lambda n: (_depth(n), n))[0]


def pick(files: Mapping[str, bytes | Member], student_file: str, *, onlinetext: bytes | None = None,
         count_note: bool = True, named: bool = True, _depth_left: int = MAX_ZIP_DEPTH, _reads: _Reads | None = None) -> Pick:
    """The file of ``files`` (name inside the submission -> bytes, or a :class:`Member` of the
    source, read only if a rule takes it) to grade, or the problem. ``named``: the submission was
    expected to use the assignment's file name (a Moodle entry, a Gradescope upload), so a note
    says when another file was graded; a folder of ``<student>.frag`` files passes False."""
    members = {n: m if isinstance(m, Member) else Member.of(m, n) for n, m in files.items()}
    members = dict(drop_junk(list(members.items())))
    reads = _reads or _Reads()
    try:
        while True:  # a file that could not be read is no longer there: choose again without it
            got = _by_name(members, student_file, reads, count_note=count_note, named=named)
            if got is None:
                got = _by_content(members, student_file, onlinetext, reads, named=named, depth_left=_depth_left)
            if got is not _AGAIN:
                return got
    except _TooMuch:
        if _reads is not None:  # inside a submitted ZIP: the entry's own choice says it
            raise
        return Pick(problem=Text(N_("your submission is too large to look into (choosing its file would read more than "
                                    "%(mib)s MiB); submit %(file)s on its own"), {"mib": MAX_ENTRY_BYTES // MiB, "file": student_file}))


def _by_name(files: dict[str, Member], student_file: str, reads: _Reads, *, count_note: bool, named: bool) -> Pick | None:
    """The file with the assignment's name (or nearly), else the only shader file; None when no
    name decides."""
    want = student_file.lower()
    by_rule = [
        ([n for n in files if _base(n) == student_file], None),
        ([n for n in files if _base(n).lower() == want], N_("graded %(chosen)s: named %(name)s; the assignment's file is %(file)s")),
        ([n for n in files if _base(n).lower() == want + ".txt"], N_("graded %(chosen)s: named %(name)s (the .txt was ignored)")),
    ]
    for names, why in by_rule:
        if names:
            name = _first(names)
            data = reads.read(files, name)
            if data is None:
                return _AGAIN
            got = Pick(name, data)
            if why:
                got.notes.append(Text(why, {"chosen": name, "name": _base(name), "file": student_file}))
            elif count_note and len(files) > 1:
                got.notes.append(Text(N_("graded %(chosen)s (of %(n)s file(s))"), {"chosen": name, "n": len(files)}))
            if len(names) > 1:
                got.notes.append(Text(N_("%(n)s files named %(file)s; graded %(chosen)s"),
                                      {"n": len(names), "file": student_file, "chosen": name}))
            return got
    shaders = [n for n in files if _is_shader(n)]
    if len(shaders) == 1:
        name = shaders[0]
        data = reads.read(files, name)
        if data is None:
            return _AGAIN
        notes = [Text(N_("graded %(chosen)s: the only shader file (the assignment's file is %(file)s)"),
                      {"chosen": name, "file": student_file})] if named else []
        return Pick(name, data, notes=notes)
    if len(shaders) > 1:
        return Pick(problem=Text(N_("several shader files (%(files)s) and none named %(file)s"),
                                 {"files": ", ".join(sorted(shaders)), "file": student_file}))
    return None


def _by_content(files: dict[str, Member], student_file: str, onlinetext: bytes | None, reads: _Reads, *,
                named: bool, depth_left: int) -> Pick:
    """The student file inside a submitted ZIP, the online text's GLSL, the only other file that
    holds a ``void main(``; else the problem, in words a student can act on."""
    zips = [n for n in files if _is_zip(n, files[n], reads)]
    zip_problems = []
    for name in sorted(zips):
        data = reads.read(files, name)
        if data is None:
            return _AGAIN
        inner = _from_zip(name, data, student_file, depth_left, reads)
        if inner.data is not None:
            return inner
        zip_problems.append(inner.problem or Text(""))
    if onlinetext is not None:
        glsl = glsl_from_onlinetext(onlinetext)
        if glsl is not None:
            return Pick("onlinetext.html", glsl.encode("utf-8"),
                        notes=[Text(N_("graded the online text (the shader was read out of the submission's HTML)"))])
    others = [n for n in files if n not in zips and _looks_like_glsl(reads.head(files[n]))]
    if len(others) == 1:
        name = others[0]
        data = reads.read(files, name)
        if data is None:
            return _AGAIN
        notes = [Text(N_("graded %(chosen)s: the only file holding a shader (the assignment's file is %(file)s)"),
                      {"chosen": name, "file": student_file})] if named else []
        return Pick(name, data, notes=notes)
    if zip_problems:
        # each ZIP's problem, in the reader's language, joined (the joining pattern is no message)
        return Pick(problem=Text("; ".join(f"%(p{i})s" for i in range(len(zip_problems))),
                                 {f"p{i}": p for i, p in enumerate(zip_problems)}))
    if onlinetext is not None and not files:
        return Pick(problem=Text(N_("the online text is not a GLSL shader (no void main()); submit %(file)s"), {"file": student_file}))
    if not files:
        return Pick(problem=Text(N_("no files were submitted")))
    listing = ", ".join(sorted(_base(n) for n in files))
    if len(others) > 1:
        return Pick(problem=Text(N_("several files hold a shader (%(files)s) and none is named %(file)s"),
                                 {"files": listing, "file": student_file}))
    return Pick(problem=Text(N_("no shader file among %(files)s; submit %(file)s"), {"files": listing, "file": student_file}))


def _from_zip(name: str, data: bytes, student_file: str, depth_left: int, reads: _Reads) -> Pick:
    if depth_left <= 0:
        return Pick(problem=Text(N_("%(zip)s is a ZIP inside ZIPs too deep to look into; submit %(file)s itself"),
                                 {"zip": _base(name), "file": student_file}))
    try:
        members, _ = read_zip_bytes(data, _base(name))
    except SourceError as exc:
        return Pick(problem=Text(N_("you submitted %(zip)s, which is not a readable ZIP (%(why)s); submit %(file)s"),
                                 {"zip": _base(name), "why": str(exc), "file": student_file}))
    inner_files = {n: m for n, m in members if not n.endswith("/")}
    got = pick(inner_files, student_file, count_note=False, _depth_left=depth_left - 1, _reads=reads)
    if got.data is None:
        return Pick(problem=Text(N_("you submitted a ZIP (%(zip)s) without %(file)s"), {"zip": _base(name), "file": student_file}))
    return Pick(f"{name}/{got.chosen}", got.data,
                notes=[Text(N_("graded %(chosen)s from inside %(zip)s"), {"chosen": got.chosen, "zip": _base(name)}), *got.notes])
