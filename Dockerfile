# The grader image: API, CLI and Celery worker. CPU workers render with Mesa llvmpipe (EGL,
# surfaceless); the `gpu` build target adds the glvnd EGL vendor file for NVIDIA's EGL, which the
# NVIDIA container runtime mounts when NVIDIA_DRIVER_CAPABILITIES includes "graphics".
FROM python:3.11-slim-bookworm AS base
RUN apt-get update \
 && apt-get install -y --no-install-recommends libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 libglvnd0 \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY pyproject.toml setup.py README.md ./
COPY grader ./grader
COPY reference_shaders ./reference_shaders
RUN pip install --no-cache-dir ".[distributed]" && useradd --create-home grader && mkdir -p /data /cache && chown grader /data /cache
USER grader
# /cache: Mesa's compiled-shader cache and the grader's prepared references; a volume there keeps
# them across restarts, so a restarted worker does not compile every shader it has seen again.
ENV GRADER_DATA_DIR=/data EGL_PLATFORM=surfaceless PYTHONUNBUFFERED=1 XDG_CACHE_HOME=/cache GRADER_CACHE=/cache/glsl-grader
EXPOSE 8000
CMD ["grader", "serve", "--host", "0.0.0.0", "--port", "8000"]

FROM base AS gpu
USER root
COPY docker/10_nvidia.json /usr/share/glvnd/egl_vendor.d/10_nvidia.json
ENV NVIDIA_VISIBLE_DEVICES=all NVIDIA_DRIVER_CAPABILITIES=graphics,compute,utility __EGL_VENDOR_LIBRARY_FILENAMES=/usr/share/glvnd/egl_vendor.d/10_nvidia.json \
    __GL_SHADER_DISK_CACHE_PATH=/cache/nvidia
USER grader
