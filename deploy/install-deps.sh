#!/usr/bin/env bash
# install-deps.sh -- the one set-up step: installs the Debian 12 packages
# Lumatrix builds and runs with.  Idempotent: when every package is already
# installed it only checks and returns (no network).  Needs root (or sudo)
# the first time.  Used by `make deps`, hence by make, make test, make run
# and .ci/run.
set -euo pipefail

PKGS=(
  build-essential pkg-config clang
  libembree-dev            # Embree 3: BVH, occlusion rays, VPL tracing
  libtinygltf-dev          # glTF 2.0 loader (C++ behind scene.h)
  libopenexr-dev openexr   # EXR through the C API; exrheader for tests
  libspng-dev              # PNG
  libjansson-dev           # JSON (stats, jobs)
  libmicrohttpd-dev        # the daemon's HTTP
  libhiredis-dev           # the farm queue
  libegl-dev libgl-dev libosmesa6-dev libegl-mesa0 libgl1-mesa-dri mesa-common-dev
  libopenblas-dev          # clustering's dense products
  assimp-testmodels        # real third-party glTF models for the loader tests
)

missing=()
for p in "${PKGS[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
[ ${#missing[@]} -eq 0 ] && exit 0

echo "install-deps: installing ${missing[*]}" >&2
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
$SUDO apt-get update
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y --no-install-recommends "${missing[@]}"
