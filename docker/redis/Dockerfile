# Redis for sites that cannot pull redis:7-alpine: Debian's redis-server on a local Debian base
# (docker/local-base.sh). docker/compose.offline.yml builds it as the compose stack's `redis`.
ARG BASE_IMAGE=local/bookworm:base
FROM ${BASE_IMAGE}
RUN set -eux; apt-get update; DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends redis-server; \
    apt-get clean; rm -rf /var/lib/apt/lists/*; mkdir -p /data; chown redis:redis /data
USER redis
WORKDIR /data
EXPOSE 6379
CMD ["redis-server", "--appendonly", "yes", "--dir", "/data", "--protected-mode", "no"]
