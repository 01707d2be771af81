#!/usr/bin/env bash
# A Debian bookworm base image made on this machine, for sites (and tests) that cannot pull from
# a registry of container images: debootstrap's minbase from the Debian mirror apt already uses,
# imported into the local Docker engine.
#
#   docker/local-base.sh [TAG]      # default TAG: local/bookworm:base; needs root, debootstrap, docker
#
# Then build the grader on it (see docs/DEPLOY.md, "Offline build"):
#   docker build --network host --build-arg BASE_IMAGE=local/bookworm:base --build-arg WHEELHOUSE=wheelhouse -t glsl-grader .
#
# Nothing is done when TAG already exists. The root file system is kept as a tarball under
# $GRADER_DOCKER_CACHE (default ~/.cache/glsl-grader-docker), named by debootstrap's version and
# the month, so a later run (or a fresh Docker data root) imports it in seconds instead of running
# debootstrap again; images built on it still take the month's security updates from apt.
# Settings: DEBIAN_MIRROR (default: the mirror apt uses for bookworm main),
#           DEBIAN_SECURITY_MIRROR (default: apt's bookworm-security source, else deb.debian.org).
set -euo pipefail

tag=${1:-local/bookworm:base}
suite=bookworm
if docker image inspect "$tag" >/dev/null 2>&1; then
  echo "local-base: $tag exists" >&2
  exit 0
fi

# The mirror apt uses for $suite (one-line .list or deb822 .sources alike).
apt_uri() {
  apt-get indextargets --format '$(RELEASE) $(COMPONENT) $(REPO_URI)' 2>/dev/null \
    | awk -v rel="$1" '$1 == rel && $2 == "main" { print $3; exit }'
}
mirror=${DEBIAN_MIRROR:-$(apt_uri "$suite")}
mirror=${mirror:-http://deb.debian.org/debian/}
security=${DEBIAN_SECURITY_MIRROR:-$(apt_uri "$suite-security")}
security=${security:-http://deb.debian.org/debian-security/}

cache=${GRADER_DOCKER_CACHE:-$HOME/.cache/glsl-grader-docker}
version=$(dpkg-query -W -f='${Version}' debootstrap 2>/dev/null || debootstrap --version | awk '{print $2}')
tarball="$cache/$suite-minbase-${version//[^A-Za-z0-9.+-]/_}-$(date +%Y-%m).tar"

if [ ! -s "$tarball" ]; then
  mkdir -p "$cache"
  work=$(mktemp -d "$cache/debootstrap.XXXXXX")
  trap 'rm -rf "$work"' EXIT
  start=$SECONDS
  echo "local-base: debootstrap --variant=minbase $suite from $mirror" >&2
  debootstrap --variant=minbase "$suite" "$work/root" "$mirror" >"$work/debootstrap.log" 2>&1 \
    || { tail -20 "$work/debootstrap.log" >&2; exit 1; }
  rm -f "$work/root/etc/apt/sources.list"
  cat >"$work/root/etc/apt/sources.list.d/debian.sources" <<EOF
Types: deb
URIs: $mirror
Suites: $suite $suite-updates
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg

Types: deb
URIs: $security
Suites: $suite-security
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
EOF
  # what the official Debian images do: no downloaded packages or indexes left in any layer
  cat >"$work/root/etc/apt/apt.conf.d/docker-clean" <<'EOF'
DPkg::Post-Invoke { "rm -f /var/cache/apt/archives/*.deb /var/cache/apt/archives/partial/*.deb /var/cache/apt/*.bin || true"; };
APT::Update::Post-Invoke { "rm -f /var/cache/apt/archives/*.deb /var/cache/apt/archives/partial/*.deb /var/cache/apt/*.bin || true"; };
Dir::Cache::pkgcache ""; Dir::Cache::srcpkgcache "";
EOF
  echo 'APT::Install-Recommends "false";' >"$work/root/etc/apt/apt.conf.d/docker-no-recommends"
  rm -rf "$work/root/var/cache/apt/archives/"*.deb "$work/root/var/lib/apt/lists/"* "$work/root/var/log/"*.log
  tar -C "$work/root" --numeric-owner -cf "$work/root.tar" .
  find "$cache" -maxdepth 1 -name "$suite-minbase-*.tar" -delete  # last month's
  mv "$work/root.tar" "$tarball"
  echo "local-base: root file system made in $((SECONDS - start)) s: $tarball" >&2
fi

docker import --change 'ENV LANG=C.UTF-8' --change 'CMD ["bash"]' \
  --message "debootstrap --variant=minbase $suite ($mirror)" "$tarball" "$tag" >/dev/null
echo "local-base: imported $tag from $tarball" >&2
