"""Which of a submission's files is the shader to grade: the same rules for a Moodle entry, a
student's folder and a Gradescope submission.

In order: a file with the assignment's name (``ggsample09.frag``), the same name in other
letter case or with ``.txt`` added (Windows hides extensions), the only shader file
(``.frag``, ``.glsl``, ``.fs``, ``.fsh``), the student file inside a ZIP the student submitted,
the GLSL of a Moodle online-text submission, the only other text file that holds a
``void main(``. A README, notes or a PDF beside the shader never compete with it. When none of
these gives one file, nothing is graded and the problem says why, in words a student can act on
("you submitted a ZIP (work.zip) without ggsample09.frag").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import PurePosixPath

from grader.instructor.lms.archive import SourceError, drop_junk, read_zip_bytes
from grader.instructor.lms.onlinetext import GLSL_MAIN, glsl_from_onlinetext

SHADER_SUFFIXES = (".frag", ".glsl", ".fs", ".fsh")
MAX_ZIP_DEPTH = 2  # a ZIP inside a ZIP inside the submission, no deeper


@dataclass
class Pick:
    chosen: str | None = None  # the file's name inside the submission ("work.zip/ggsample09.frag", "onlinetext.html")
    data: bytes | None = None
    problem: str | None = None  # why nothing was chosen
    notes: list[str] = field(default_factory=list)


def _base(name: str) -> str:
    return PurePosixPath(name).name


def _depth(name: str) -> int:
    return name.count("/")


def _is_shader(name: str) -> bool:
    low = _base(name).lower()
    return low.endswith(SHADER_SUFFIXES) or any(low.endswith(s + ".txt") for s in SHADER_SUFFIXES)


def _is_zip(name: str, data: bytes) -> bool:
    return _base(name).lower().endswith(".zip") or data[:4] == b"PK\x03\x04"


def _looks_like_glsl(data: bytes) -> bool:
    if b"\0" in data[:4096]:
        return False
    return bool(GLSL_MAIN.search(data[:65536].decode("utf-8", errors="replace")))


def _first(names: list[str]) -> str:
    return sorted(names, key=lambda n: (_depth(n), n))[0]


def pick(files: dict[str, bytes], student_file: str, *, onlinetext: bytes | None = None,
         count_note: bool = True, named: bool = True, _depth_left: int = MAX_ZIP_DEPTH) -> Pick:
    """The file of ``files`` (name inside the submission -> bytes) to grade, or the problem.
    ``named``: the submission was expected to use the assignment's file name (a Moodle entry,
    a Gradescope upload), so a note says when another file was graded; a folder of
    ``<student>.frag`` files passes False."""
    files = dict(drop_junk(list(files.items())))
    want = student_file.lower()
    by_rule = [
        ([n for n in files if _base(n) == student_file], None),
        ([n for n in files if _base(n).lower() == want], "named {name}; the assignment's file is " + student_file),
        ([n for n in files if _base(n).lower() == want + ".txt"], "named {name} (the .txt was ignored)"),
    ]
    for names, why in by_rule:
        if names:
            name = _first(names)
            got = Pick(name, files[name])
            if why:
                got.notes.append("graded " + name + ": " + why.format(name=_base(name)))
            elif count_note and len(files) > 1:
                got.notes.append(f"graded {name} (of {len(files)} file(s))")
            if len(names) > 1:
                got.notes.append(f"{len(names)} files named {student_file}; graded {name}")
            return got
    shaders = [n for n in files if _is_shader(n)]
    if len(shaders) == 1:
        name = shaders[0]
        notes = [f"graded {name}: the only shader file (the assignment's file is {student_file})"] if named else []
        return Pick(name, files[name], notes=notes)
    if len(shaders) > 1:
        return Pick(problem=f"several shader files ({', '.join(sorted(shaders))}) and none named {student_file}")
    zips = [n for n in files if _is_zip(n, files[n])]
    zip_problems = []
    for name in sorted(zips):
        inner = _from_zip(name, files[name], student_file, _depth_left)
        if inner.data is not None:
            return inner
        zip_problems.append(inner.problem or "")
    if onlinetext is not None:
        glsl = glsl_from_onlinetext(onlinetext)
        if glsl is not None:
            return Pick("onlinetext.html", glsl.encode("utf-8"),
                        notes=["graded the online text (the shader was read out of the submission's HTML)"])
    others = [n for n in files if not _is_zip(n, files[n]) and _looks_like_glsl(files[n])]
    if len(others) == 1:
        name = others[0]
        notes = [f"graded {name}: the only file holding a shader (the assignment's file is {student_file})"] if named else []
        return Pick(name, files[name], notes=notes)
    if zip_problems:
        return Pick(problem="; ".join(zip_problems))
    if onlinetext is not None and not files:
        return Pick(problem=f"the online text is not a GLSL shader (no void main()); submit {student_file}")
    if not files:
        return Pick(problem="no files were submitted")
    listing = ", ".join(sorted(_base(n) for n in files))
    if len(others) > 1:
        return Pick(problem=f"several files hold a shader ({listing}) and none is named {student_file}")
    return Pick(problem=f"no shader file among {listing}; submit {student_file}")


def _from_zip(name: str, data: bytes, student_file: str, depth_left: int) -> Pick:
    if depth_left <= 0:
        return Pick(problem=f"{_base(name)} is a ZIP inside ZIPs too deep to look into; submit {student_file} itself")
    try:
        members, _ = read_zip_bytes(data, _base(name))
    except SourceError as exc:
        return Pick(problem=f"you submitted {_base(name)}, which is not a readable ZIP ({exc}); submit {student_file}")
    inner_files = {n: d for n, d in drop_junk(members) if not n.endswith("/")}
    got = pick(inner_files, student_file, count_note=False, _depth_left=depth_left - 1)
    if got.data is None:
        return Pick(problem=f"you submitted a ZIP ({_base(name)}) without {student_file}")
    return Pick(f"{name}/{got.chosen}", got.data, notes=[f"graded {got.chosen} from inside {_base(name)}", *got.notes])
