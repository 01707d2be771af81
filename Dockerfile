# The grader image: API, CLI and Celery worker. CPU workers render with Mesa llvmpipe (EGL,
# surfaceless); the `gpu` build target points glvnd at NVIDIA's EGL (docker/10_nvidia.json), which
# the NVIDIA container runtime mounts when NVIDIA_DRIVER_CAPABILITIES includes "graphics".
#
#   docker build -t glsl-grader .                      # online: python:3.11-slim-bookworm, packages from PyPI
#   docker build --target gpu -t glsl-grader:gpu .     # the GPU worker
#   # offline (no registry, no package index; docs/DEPLOY.md): a local Debian base and a wheelhouse
#   docker/local-base.sh && pip wheel ".[distributed]" -w wheelhouse
#   docker build --network host --build-arg BASE_IMAGE=local/bookworm:base --build-arg WHEELHOUSE=wheelhouse -t glsl-grader .
#
# BASE_IMAGE: any Debian bookworm image; where it has no python3 (a plain Debian base), Debian's
# Python 3.11 is installed. The grader lives in a virtual environment, /opt/venv, on either base.
# WHEELHOUSE: a folder of wheels inside the build context (`pip wheel ".[distributed]" -w DIR`),
# installed with --no-index; empty (the default) installs the source from the package index.
# The runtime image has no compilers, no test dependencies and no build context: the packages are
# installed in the `deps` and `build` stages and only /opt/venv is copied out, in two layers (the
# dependencies, then the grader's own files). Few layers (a vfs-backed engine copies the whole
# file system for each one).
ARG BASE_IMAGE=python:3.11-slim-bookworm

FROM ${BASE_IMAGE} AS runtime
# /cache: Mesa's compiled-shader cache and the grader's prepared references; a volume there keeps
# them across restarts, so a restarted worker does not compile every shader it has seen again.
ENV PATH=/opt/venv/bin:$PATH GRADER_DATA_DIR=/data EGL_PLATFORM=surfaceless PYTHONUNBUFFERED=1 \
    XDG_CACHE_HOME=/cache GRADER_CACHE=/cache/glsl-grader
RUN set -eux; export DEBIAN_FRONTEND=noninteractive; \
    pkgs="libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libgbm1 libglvnd0"; \
    command -v python3 >/dev/null || pkgs="$pkgs python3 python3-venv"; \
    apt-get update; apt-get install -y --no-install-recommends $pkgs; \
    apt-get clean; rm -rf /var/lib/apt/lists/*; \
    useradd --create-home --uid 10001 grader; mkdir -p /data /cache; chown grader /data /cache
# glvnd's vendor file for NVIDIA's EGL, used by the gpu target only (__EGL_VENDOR_LIBRARY_FILENAMES
# there): outside glvnd's search folder it changes nothing for the CPU image, and here it makes the
# gpu stage a single instruction
COPY docker/10_nvidia.json /usr/share/glsl-grader/10_nvidia.json
# the image's settings come before the big layers: each instruction is a copy of the whole file
# system on some storage drivers (vfs), and the small stage above is built once and cached
WORKDIR /home/grader
USER grader
EXPOSE 8000
CMD ["grader", "serve", "--host", "0.0.0.0", "--port", "8000"]

# The build is three stages so that a rebuild after a change to the grader's own code reinstalls
# the grader alone, not its 560 MB of dependencies. `wheels` sorts the context: the dependencies'
# wheels (a wheelhouse build, marked offline) and their list, read from pyproject.toml, go to /deps. `deps`
# installs them into /opt/venv: Docker's cache compares what COPY copies by content, and no build
# argument is in scope there (an ARG makes every RUN after it a miss once its value changes, and
# each offline build has a wheelhouse of its own), so this layer is reused until pyproject.toml or
# a dependency's wheel changes. `build` installs the grader's own wheel over it with --no-deps,
# `pip check` proves the two agree, and its files are gathered in /grader for the image.
FROM runtime AS wheels
USER root
ARG WHEELHOUSE=
# the context is what .dockerignore lets through: the package's sources and wheelhouse/
COPY . /src
RUN set -eux; mkdir /deps; \
    if [ -n "$WHEELHOUSE" ]; then touch /deps/offline; cp "/src/$WHEELHOUSE"/*.whl /deps/; rm -f /deps/glsl_grader-*.whl; fi; \
    python3 -c "import tomllib; p = tomllib.load(open('/src/pyproject.toml', 'rb'))['project']; \
print('\n'.join(p['dependencies'] + p['optional-dependencies']['distributed']))" > /deps/requirements.txt

FROM runtime AS deps
USER root
COPY --from=wheels /deps /deps
RUN set -eux; python3 -m venv /opt/venv; \
    if [ -e /deps/offline ]; then \
      pip install --no-cache-dir --no-index --find-links /deps -r /deps/requirements.txt; \
    else \
      pip install --no-cache-dir -r /deps/requirements.txt; \
    fi; \
    rm -rf /deps

FROM deps AS build
ARG WHEELHOUSE=
COPY . /src
RUN set -eux; \
    if [ -n "$WHEELHOUSE" ]; then \
      pip install --no-cache-dir --no-index --no-deps --find-links "/src/$WHEELHOUSE" glsl-grader; \
    else \
      pip install --no-cache-dir --no-deps /src; \
    fi; \
    pip --no-cache-dir check; grader --help >/dev/null; \
    cd /opt/venv; mkdir /grader; \
    cp -a --parents bin/grader lib/python3*/site-packages/grader lib/python3*/site-packages/glsl_grader-*.dist-info /grader/

# The CPU image (also the last stage below, so a plain `docker build .` gives it): the runtime
# stage (user grader, settings, command) and the virtual environment, nothing of the build.
FROM runtime AS base
COPY --from=deps /opt/venv /opt/venv
COPY --from=build /grader/ /opt/venv/

FROM base AS gpu
ENV NVIDIA_VISIBLE_DEVICES=all NVIDIA_DRIVER_CAPABILITIES=graphics,compute,utility \
    __EGL_VENDOR_LIBRARY_FILENAMES=/usr/share/glsl-grader/10_nvidia.json __GL_SHADER_DISK_CACHE_PATH=/cache/nvidia

# The default target: the CPU image. (The gpu stage makes glvnd use NVIDIA's EGL only, which
# cannot render where the NVIDIA runtime has mounted no driver.)
FROM base AS cpu
