"""Packaging that pyproject.toml cannot say on its own.

Every ``grader`` package is found automatically, with its data (page templates and any other
non-Python file beside the code). The assignments stay at the top of the repository, in
``reference_shaders/`` (part of the agreed layout), and ship inside the wheel as the data
package ``grader/reference_shaders/``, where :func:`grader.assignment.shaders_root` finds them
in an installed grader with no environment variable.
"""

from pathlib import Path

from setuptools import find_packages, setup

HERE = Path(__file__).parent
SHADERS = "grader.reference_shaders"


def _data(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*")
                  if p.is_file() and "__pycache__" not in p.parts and p.suffix not in (".py", ".pyc"))


packages = find_packages(include=["grader", "grader.*"])
setup(
    packages=[*packages, SHADERS],
    package_dir={SHADERS: "reference_shaders"},
    package_data={**{pkg: _data(HERE / pkg.replace(".", "/")) for pkg in packages},
                  SHADERS: _data(HERE / "reference_shaders")},
)
