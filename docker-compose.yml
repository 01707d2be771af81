# The grading service scaled out: one API, any number of workers, Redis between them.
#
#   docker compose up --build                          # api on http://127.0.0.1:8000, one CPU worker
#   docker compose up --build --scale worker=4         # four CPU workers
#   docker compose --profile gpu up --build gpu-worker # a worker on an NVIDIA GPU (NVIDIA container runtime)
#   docker compose -f docker-compose.yml -f docker/compose.offline.yml up --build   # no registry (docs/DEPLOY.md)
#
# Course textures: put them in ./assets (never in the image) and set GRADER_ASSETS=/assets.
# The grader's data (submissions, tokens, results) lives on the grader-data volume: `docker
# compose down` keeps it, `down -v` deletes it. docs/DEPLOY.md has the whole deployment.
x-grader-env: &grader-env
  GRADER_BROKER_URL: redis://redis:6379/0
  GRADER_TIMEOUT: "10"
  GRADER_ASSETS: ${GRADER_ASSETS:-}

services:
  redis:
    image: redis:7-alpine
    command: ["redis-server", "--appendonly", "yes"]
    volumes: ["redis-data:/data"]
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s

  api:
    image: ${GRADER_IMAGE:-glsl-grader}
    build: {context: ., target: base}  # the CPU image (a plain `docker build .` gives the same)
    environment:
      <<: *grader-env
      GRADER_DATA_DIR: /data
    ports: ["127.0.0.1:8000:8000"]
    volumes: ["grader-data:/data", "./assets:/assets:ro"]
    depends_on:
      redis: {condition: service_healthy}
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/readyz')"]
      interval: 10s

  worker:
    image: ${GRADER_IMAGE:-glsl-grader}
    build: {context: ., target: base}
    command: ["grader", "worker", "--concurrency", "2"]
    environment:
      <<: *grader-env
      GRADER_MAX_TASKS_PER_CHILD: "1000"
    volumes: ["./assets:/assets:ro", "shader-cache:/cache"]  # compiled shaders outlive a restart
    depends_on:
      redis: {condition: service_healthy}
    # each worker process holds about 1.2 GB of address space (LLVM); give the container room
    deploy:
      resources:
        limits: {memory: 4g}

  gpu-worker:
    profiles: ["gpu"]
    image: ${GRADER_GPU_IMAGE:-glsl-grader:gpu}
    build:
      context: .
      target: gpu
    command: ["grader", "worker", "--concurrency", "4"]
    environment:
      <<: *grader-env
      NVIDIA_DRIVER_CAPABILITIES: graphics,compute,utility
    volumes: ["./assets:/assets:ro", "gpu-shader-cache:/cache"]
    depends_on:
      redis: {condition: service_healthy}
    runtime: nvidia
    deploy:
      resources:
        reservations:
          devices:
            - driver: nvidia
              count: 1
              capabilities: [gpu, graphics]

volumes:
  redis-data:
  grader-data:
  shader-cache:
  gpu-shader-cache:
