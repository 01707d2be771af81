#!/usr/bin/env bash
# The Debian packages the grader and its whole test suite need, installed when missing.
# Used by `make test` (and so by .ci/run) and `make run`; quick when everything is there.
#   scripts/system-deps.sh          runtime and test packages
#   scripts/system-deps.sh runtime  only what grading needs (Mesa EGL)
set -euo pipefail

runtime=(libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libgbm1)  # libgl1: libGL.so.1, which moderngl's EGL backend loads
# the page test drives Debian's Chromium; Celery tests start their own Redis; the image tests
# (tests/deploy/test_docker.py) build with the Docker engine on a base made by debootstrap; a Japanese
# font, so that Chromium draws the Japanese pages (scripts/screenshots.py) instead of empty boxes
tests=(chromium redis-server docker-compose docker.io debootstrap fonts-ipafont-gothic)

need=()
for pkg in "${runtime[@]}"; do dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg"); done
python3 -c "import venv, ensurepip" >/dev/null 2>&1 || need+=(python3-venv)
if [ "${1:-all}" != runtime ]; then
  command -v chromium >/dev/null 2>&1 || need+=(chromium)
  command -v redis-server >/dev/null 2>&1 || need+=(redis-server)
  dpkg -s fonts-ipafont-gothic >/dev/null 2>&1 || need+=(fonts-ipafont-gothic)
  command -v docker-compose >/dev/null 2>&1 || need+=(docker-compose)
  for tool in dockerd:docker.io debootstrap:debootstrap; do  # in /usr/sbin, off a user's PATH
    command -v "${tool%:*}" >/dev/null 2>&1 || [ -x "/usr/sbin/${tool%:*}" ] || need+=("${tool#*:}")
  done
fi
[ ${#need[@]} -eq 0 ] && exit 0

if ! command -v apt-get >/dev/null 2>&1; then
  echo "system-deps: this machine has no apt-get; install these (or their equivalents) by hand: ${need[*]}" >&2
  exit 1
fi
if [ "$(id -u)" -eq 0 ]; then
  run=()
elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
  run=(sudo -n)
else
  echo "system-deps: missing Debian packages: ${need[*]}" >&2
  echo "system-deps: run as root, or install them first: sudo apt-get install ${need[*]}" >&2
  exit 1
fi
echo "system-deps: installing ${need[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
"${run[@]}" apt-get update -qq
"${run[@]}" apt-get install -y -qq --no-install-recommends "${need[@]}"
