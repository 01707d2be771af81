"""Gradescope: a real autograder (``autograder.zip``) and its ``results.json``.

Gradescope's autograder specification (gradescope/autograder_samples docs/specs.md, published at
gradescope-autograders.readthedocs.io/en/latest/specs/): the zip holds ``setup.sh`` (run once,
as root, when the image is built; Ubuntu, apt) and ``run_autograder`` at its root; they land in
``/autograder/source``. For each submission Gradescope starts a container, puts the student's
files in ``/autograder/submission/``, runs ``/autograder/run_autograder`` with ``/autograder`` as
the working directory, and uploads ``/autograder/results/results.json``: ``score``,
``execution_time`` (seconds), ``output`` (shown to the student), ``tests[]`` with ``name``,
``score``, ``max_score``, ``status`` ("passed" or "failed", which colours the test; added to the
format with gradescope/gradescope-utils PR 27), ``output`` and ``visibility``: ``hidden`` is
never shown to students, ``after_published`` is shown once grades are published, ``visible``
always. Standard output goes to the instructor only.

Hidden cases are ``hidden`` and named "hidden case N": their names and SSIM never reach a
student. The compiler's messages appear once, in the "Compiles and links" test, with the
student's line numbers. The submitted file is chosen like ``grader bulk`` chooses (:mod:`.pick`),
so a README beside the shader never becomes a second submission.
"""

from __future__ import annotations

import json
import os
import stat
import time
import zipfile
from importlib import metadata
from pathlib import Path

from grader.engine.result import Result, Status
from grader.fileio import atomic_write
from grader.i18n import N_, Text, translator
from grader.instructor.feedback import diagnostic_lines, feedback_lines, status_words
from grader.instructor.lms.base import ExportContext, Exporter
from grader.instructor.run import Entry

DEFAULT_ROOT = "/autograder"
VISIBLE, HIDDEN = "visible", "hidden"


def results_json(result: Result, output: str, *, execution_time: float | None = None, lang: str | None = None) -> dict:
    """The results.json object for one graded submission; its ``output`` fields in ``lang``
    (the test names stay English: Gradescope's instructors' views and regrade requests key on
    them)."""
    _ = translator(lang)
    graded = result.status == Status.graded
    shown = result.localized(lang)
    diag = "\n".join(line for d in result.diagnostics for line in diagnostic_lines(d, lang))
    compiled = result.status not in (Status.compile_error, Status.link_error, Status.rejected)
    tests = [{"name": "Compiles and links", "score": 0.0, "max_score": 0.0,
              "status": "passed" if compiled else "failed", "visibility": VISIBLE,
              "output": diag or (_(N_("compiled and linked")) if compiled else shown.message)}]
    hidden_n = 0
    for c, per_case in zip(result.cases, result.worths()):  # each case's share, adding up to max_score
        if c.visible:
            name, vis = c.name, VISIBLE
            detail = (f"SSIM {c.ssim:.4f}" if c.ssim is not None else "") + (f", relief {c.relief:.2f}" if c.relief is not None else "")
        else:
            hidden_n += 1
            name, vis, detail = f"hidden case {hidden_n}", HIDDEN, ""
        earned = c.points if c.points is not None else c.score * per_case  # ramped per case, or (ramp = "mean") the raw share
        tests.append({"name": name, "score": round(earned, 2), "max_score": per_case,
                      "status": "passed" if graded and not c.short() else "failed",  # full marks for the case
                      "visibility": vis, "output": detail})
    if not result.cases:  # nothing rendered: the case tests still add up to the assignment's points, all failed
        tests.append({"name": "Render and compare", "score": 0.0, "max_score": round(result.max_score, 2),
                      "status": "failed", "visibility": VISIBLE,
                      "output": _(N_("not rendered: %(status)s")) % {"status": status_words(result, lang)}})
    got: dict = {"score": round(result.score, 2) if graded else 0.0, "output": output, "tests": tests,
                 "visibility": VISIBLE, "stdout_visibility": HIDDEN,
                 "extra_data": {"status": result.status.value, "flags": result.flags, "assets": result.assets,
                                "textures": result.textures, "grader_version": result.grader_version,
                                "findings": [f.model_dump(mode="json") for f in result.for_student().findings]}}
    if execution_time is not None:
        got["execution_time"] = round(execution_time, 2)
    return got


class GradescopeExporter(Exporter):
    """``grader bulk --gradescope``: a results.json per entry (what the autograder would have said)."""

    name = "gradescope"
    folders = ("gradescope",)

    def enabled(self, ctx: ExportContext) -> bool:
        return bool(ctx.options.get("gradescope"))

    def write(self, ctx: ExportContext) -> None:
        for row in ctx.summary.rows:
            if row.result is None:
                continue
            folder = ctx.out / "gradescope" / row.key
            folder.mkdir(parents=True, exist_ok=True)
            lang = ctx.options.get("lang")
            body = results_json(row.result, "\n".join(feedback_lines(row.result, row.entry, zero=True, lang=lang)),
                                execution_time=row.result.elapsed_s, lang=lang)
            atomic_write(ctx.wrote(folder / "results.json"), json.dumps(body, indent=2, ensure_ascii=False).encode())


# --- the autograder inside Gradescope's container --------------------------------------------------

def grade_submission(assignment: str, root: Path, *, assets: str | None = None, timeout_s: float | None = None,
                     lang: str | None = None) -> dict:
    """Grade ``<root>/submission`` and write ``<root>/results/results.json``, its texts in
    ``lang``; returns the object."""
    from grader.engine import assignment as assignment_mod
    from grader.instructor.lms.archive import read_folder
    from grader.sandbox import PoolConfig, WorkerPool

    start = time.perf_counter()
    a = assignment_mod.load(assignment)
    files, _ = read_folder(root / "submission") if (root / "submission").is_dir() else ([], [])
    entry = Entry("submission", "submission", "file", files={n: d for n, d in files if not n.endswith("/")})
    entry.choose(a.spec.assignment.student_file)
    if entry.data is None:
        result = Result(assignment=a.name, status=Status.rejected, max_score=a.spec.assignment.max_score,
                        message=entry.problem or Text(N_("nothing to grade was submitted")))
    else:
        config = PoolConfig(assignment=assignment, assets=assets, workers=1,
                            **({"timeout_s": timeout_s} if timeout_s else {}))
        with WorkerPool(config) as pool:
            outcome = pool.grade(entry.data)
            if outcome.abandoned:  # the container starved the worker: one more try before a verdict of none
                outcome = pool.grade(entry.data)
        result = outcome.result.with_notes(entry.notes)
    body = results_json(result, "\n".join(feedback_lines(result, entry, zero=True, lang=lang)),
                        execution_time=time.perf_counter() - start, lang=lang)
    (root / "results").mkdir(parents=True, exist_ok=True)
    atomic_write(root / "results" / "results.json", json.dumps(body, indent=2, ensure_ascii=False).encode())
    return body


# --- autograder.zip ---------------------------------------------------------------------------------

SETUP_SH = r"""#!/usr/bin/env bash
# Gradescope runs this once, as root, when it builds the autograder's image (Ubuntu).
# It installs Mesa's EGL (software OpenGL: llvmpipe) and the grader, and renders the references
# once so that no submission waits for them.
set -euxo pipefail
export DEBIAN_FRONTEND=noninteractive
SRC=/autograder/source
apt-get update
apt-get install -y --no-install-recommends ca-certificates python3 python3-venv python3-pip \
    libegl1 libegl-mesa0 libgl1-mesa-dri libgles2 libgbm1 libglib2.0-0
PY=""
for c in python3.13 python3.12 python3.11; do
    if command -v "$c" >/dev/null; then PY="$c"; break; fi
done
if [ -z "$PY" ]; then  # Ubuntu 22.04: Python 3.10 by default, the grader needs 3.11
    apt-get install -y --no-install-recommends python3.11 python3.11-venv
    PY=python3.11
fi
"$PY" -m venv /autograder/venv
/autograder/venv/bin/pip install --upgrade pip
/autograder/venv/bin/pip install -r "$SRC/requirements.txt"
mkdir -p /autograder/cache
cd "$SRC"
GRADER_CACHE=/autograder/cache PYTHONPATH="$SRC" /autograder/venv/bin/python -m grader.cli grade \
    "$SRC/reference_shaders/{assignment}/{reference}" --assignment {assignment} --data "$SRC" >/dev/null
"""

RUN_AUTOGRADER = r"""#!/usr/bin/env bash
# Gradescope runs this for every submission: it grades /autograder/submission and writes
# /autograder/results/results.json. For a test outside Gradescope: AUTOGRADER_ROOT moves
# /autograder, GRADER_PYTHON names the Python that has the grader's dependencies.
ROOT="${{AUTOGRADER_ROOT:-/autograder}}"
SRC="$(cd "$(dirname "${{BASH_SOURCE[0]}}")" && pwd)"
[ -d "$SRC/grader" ] || SRC="$ROOT/source"
PY="${{GRADER_PYTHON:-$ROOT/venv/bin/python}}"
[ -x "$PY" ] || PY=python3
export PYTHONPATH="$SRC${{PYTHONPATH:+:$PYTHONPATH}}"
export GRADER_CACHE="${{GRADER_CACHE:-$ROOT/cache}}"
# the course's textures and language travel in $SRC/course.json (grader gradescope package --data)
unset GRADER_ASSETS GRADER_LANGUAGE
cd "$ROOT"
exec "$PY" -m grader.cli gradescope run --assignment {assignment} --root "$ROOT" --data "$SRC"
"""

RUNTIME_DEPENDENCIES = ("moderngl", "glcontext", "numpy", "pillow", "scikit-image", "opencv-python-headless",
                        "flip-evaluator", "pydantic", "pydantic-settings", "typer", "rich")


def _requirements() -> str:
    """The grader's runtime dependencies, as this installation pins them (the service's are left out)."""
    lines = []
    try:
        reqs = metadata.requires("glsl-grader") or []
    except metadata.PackageNotFoundError:
        reqs = []
    by_name = {r.split(";")[0].split(">")[0].split("=")[0].split("<")[0].strip().lower(): r.split(";")[0].strip()
               for r in reqs if "extra ==" not in r}
    for name in RUNTIME_DEPENDENCIES:
        lines.append(by_name.get(name, name))
    return "\n".join(lines) + "\n"


def _add(zf: zipfile.ZipFile, name: str, data: bytes, executable: bool = False) -> None:
    info = zipfile.ZipInfo(name, date_time=(2024, 1, 1, 0, 0, 0))
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = ((0o755 if executable else 0o644) | stat.S_IFREG) << 16
    zf.writestr(info, data)


def package(assignment: str, out: Path, *, assets: str | None = None, lang: str | None = None) -> list[str]:
    """Write Gradescope's ``autograder.zip``: setup.sh and run_autograder at the root, the grader's
    code, the assignment, and the course: ``course.json`` with its language and (with ``assets``)
    the course textures in ``assets/``, which both scripts read with ``--data``, so the
    autograder grades and speaks as the course does. Returns the zip's names."""
    from grader.engine import assignment as assignment_mod
    from grader.engine.assets import resolve

    a = assignment_mod.load(assignment)
    package_dir = Path(__file__).resolve().parents[2]  # grader/, this file being grader/instructor/lms/gradescope.py
    names: list[str] = []
    with zipfile.ZipFile(out, "w") as zf:
        course: dict[str, str] = {"language": lang} if lang else {}
        if assets is not None:
            folder = resolve(assets).folder or Path(assets)
            for tex in sorted(p for p in folder.iterdir() if p.suffix.lower() in (".tga", ".png", ".jpg", ".jpeg")):
                _add(zf, f"assets/{tex.name}", tex.read_bytes())
                names.append(f"assets/{tex.name}")
            course["assets"] = "assets"  # relative to course.json's folder, wherever Gradescope unpacks it
        _add(zf, "course.json", (json.dumps(course, indent=2) + "\n").encode())
        setup = SETUP_SH.replace("{assignment}", a.name).replace("{reference}", a.spec.shaders.reference)
        _add(zf, "setup.sh", setup.encode(), executable=True)
        _add(zf, "run_autograder", RUN_AUTOGRADER.format(assignment=a.name).encode(), executable=True)
        _add(zf, "requirements.txt", _requirements().encode())
        names += ["course.json", "setup.sh", "run_autograder", "requirements.txt"]
        names += _add_tree(zf, package_dir, a)
    os.chmod(out, 0o644)
    return names


def _add_tree(zf: zipfile.ZipFile, package_dir: Path, a) -> list[str]:
    """The grader's code (no reference_shaders: only the assignment's own) and the assignment."""
    names = []
    for path in sorted(package_dir.rglob("*")):
        rel = path.relative_to(package_dir)
        if path.is_file() and "__pycache__" not in rel.parts and path.suffix != ".pyc" and rel.parts[0] != "reference_shaders":
            _add(zf, f"grader/{rel.as_posix()}", path.read_bytes())
            names.append(f"grader/{rel.as_posix()}")
    for path in sorted(a.folder.rglob("*")):
        if path.is_file() and "__pycache__" not in path.parts:
            name = f"reference_shaders/{a.name}/{path.relative_to(a.folder).as_posix()}"
            _add(zf, name, path.read_bytes())
            names.append(name)
    return names
