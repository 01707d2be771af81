# The compose stack built without a registry of container images or the package index: the grader
# on a local Debian base from a wheelhouse, Redis from Debian's redis-server (docs/DEPLOY.md,
# "Offline build").
#
#   docker/local-base.sh          # local/bookworm:base from the Debian mirror (root, debootstrap)
#   docker/wheelhouse.sh          # wheelhouse/, where the package index (or a mirror) is reachable
#   docker compose -f docker-compose.yml -f docker/compose.offline.yml up --build --scale worker=2
#
# Paths here are relative to the first file's folder (the checkout), as compose resolves them.
# BASE_IMAGE and WHEELHOUSE (environment or .env) choose another base or wheelhouse folder.
services:
  redis:
    image: local/grader-redis
    build:
      context: docker/redis
      network: host  # apt-get reaches the Debian mirror as the host does
      args: {BASE_IMAGE: "${BASE_IMAGE:-local/bookworm:base}"}
    command: ["redis-server", "--appendonly", "yes", "--dir", "/data", "--protected-mode", "no"]

  api:
    build: &offline-build
      context: .
      target: base
      network: host
      args:
        BASE_IMAGE: "${BASE_IMAGE:-local/bookworm:base}"
        WHEELHOUSE: "${WHEELHOUSE:-wheelhouse}"

  worker:
    build: *offline-build

  gpu-worker:
    build:
      <<: *offline-build
      target: gpu
