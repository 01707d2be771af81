# The grading service scaled out: one API, any number of workers, Redis between them.
#
#   docker compose up --build                          # api on http://127.0.0.1:8000, one CPU worker
#   docker compose up --build --scale worker=4         # four CPU workers
#   docker compose --profile gpu up --build gpu-worker # a worker on an NVIDIA GPU (NVIDIA container runtime)
#
# Course textures: put them in ./assets (never in the image) and set GRADER_ASSETS=/assets.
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
    build: .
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
    build: .
    command: ["celery", "-A", "grader.distributed", "worker", "--concurrency", "2", "--loglevel", "INFO"]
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
    build:
      context: .
      target: gpu
    command: ["celery", "-A", "grader.distributed", "worker", "--concurrency", "4", "--loglevel", "INFO"]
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
