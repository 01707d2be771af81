#!/usr/bin/env bash
# The wheelhouse for an offline image build: the grader's wheel and every wheel it needs
# (with the `distributed` extra), made where the package index (or a mirror of it) is reachable.
#
#   docker/wheelhouse.sh [DIR] [PYTHON]     # default DIR: wheelhouse/ in the checkout, PYTHON: /usr/bin/python3
#
# PYTHON must be the Python the image will run, to its patch release: environment markers pick
# the wheels (on Debian bookworm's Python 3.11.2 the Redis client needs async-timeout, which it
# does not on 3.11.3 and later). For the local Debian base (docker/local-base.sh) that is Debian
# bookworm's python3; for the default python:3.11-slim-bookworm base, that image's python.
# The wheels are built in a virtual environment of PYTHON kept under $GRADER_DOCKER_CACHE
# (default ~/.cache/glsl-grader-docker); DIR is emptied first, so it holds exactly this build.
# It packages the checkout it belongs to, from whatever folder it is run.
set -euo pipefail
checkout=$(cd "$(dirname "$0")/.." && pwd)
dir=$(realpath -m "${1:-$checkout/wheelhouse}")
cd "$checkout"
python=${2:-/usr/bin/python3}
cache=${GRADER_DOCKER_CACHE:-$HOME/.cache/glsl-grader-docker}
tag=$("$python" -c 'import platform; print(platform.python_version())')
venv="$cache/wheel-venv-$tag"
if [ ! -x "$venv/bin/pip" ]; then
  mkdir -p "$cache"
  "$python" -m venv "$venv"
fi
# Built from a copy of the package's files: setuptools would otherwise put whatever a former build
# left in build/lib (a module since moved or deleted) into the wheel.
src=$(mktemp -d)
trap 'rm -rf "$src"' EXIT
tar -c --exclude=__pycache__ --exclude='*.pyc' pyproject.toml setup.py README.md grader reference_shaders | tar -C "$src" -x
rm -rf "$dir"
mkdir -p "$dir"
"$venv/bin/pip" wheel --quiet --disable-pip-version-check "$src[distributed]" -w "$dir"
echo "wheelhouse: $(ls "$dir" | wc -l) wheels for Python $tag in $dir" >&2
