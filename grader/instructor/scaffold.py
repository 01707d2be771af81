"""``grader assignment new``: a new assignment folder, started from an installed one."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

from grader.engine import assignment as assignment_mod
from grader.settings import DEFAULT_ASSIGNMENT

EDIT_FIRST = ("the vertex shader", "starter.frag", "reference.frag")
_NAME = re.compile(r"^[a-z][a-z0-9_-]{1,40}$")


def new(name: str, template: str = DEFAULT_ASSIGNMENT, root: Path | None = None) -> Path:
    """Copy ``template``'s spec and shaders into ``root/name`` with an empty calibration set."""
    if not _NAME.match(name):
        raise ValueError(f"{name!r}: use 2-41 lower-case letters, digits, '-' or '_', starting with a letter")
    src = assignment_mod.load(template)
    root = Path(root) if root else assignment_mod.shaders_root()
    dest = root / name
    if dest.exists():
        raise FileExistsError(f"{dest} exists already")
    spec = src.spec
    files = {spec.shaders.vertex, spec.shaders.starter, spec.shaders.reference}
    files |= {c.vertex for c in spec.cases if c.vertex}
    dest.mkdir(parents=True)
    for rel in files:
        (dest / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src.folder / rel, dest / rel)
    text = (src.folder / "assignment.toml").read_text(encoding="utf-8")
    text = re.sub(r'(?m)^name = "[^"]*"', f'name = "{name}"', text, count=1)
    (dest / "assignment.toml").write_text(text, encoding="utf-8")
    cal = dest / "calibration"
    (cal / "good").mkdir(parents=True)
    (cal / "bad").mkdir()
    (cal / "calibration.toml").write_text(
        "# Known-good rewrites (good/) and one-feature-broken shaders (bad/), each with its expected\n"
        "# band in points. `grader calibrate --check` gates on them.\nmargin = 5.0\n\n"
        "# [[shaders]]\n# file = \"bad/starter.frag\"\n# low = 0\n# high = 5\n# why = \"starter unchanged\"\n",
        encoding="utf-8")
    assignment_mod.load(dest)  # the copy must load
    return dest
