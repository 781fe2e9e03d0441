#!/usr/bin/env bash
# install-deps.sh -- the one set-up step: installs the Debian 12 packages
# Lumatrix builds and runs with.  Idempotent: when every package is already
# installed it only checks and returns (no network).  Needs root (or sudo)
# the first time.  Used by `make deps`, hence by make, make test, make run
# and .ci/run.  LUMATRIX_DEPS=runtime (deploy/Containerfile) leaves out
# what only the tests and editors use (TEST_PKGS, node, the npm package).
set -euo pipefail

PKGS=(
  build-essential pkg-config clang
  libclang-rt-14-dev       # the fuzz targets: libFuzzer and ASan runtimes (a recommends of clang)
  libembree-dev            # Embree 3: BVH, occlusion rays, VPL tracing
  libtinygltf-dev          # glTF 2.0 loader (C++ behind scene.h)
  libdraco-dev             # KHR_draco_mesh_compression (renderer/gltf_draco.cc, -ldraco)
  libmeshoptimizer-dev     # EXT_meshopt_compression (renderer/gltf_meshopt.cc, -lmeshoptimizer)
  nlohmann-json3-dev libstb-dev  # tinygltf's own code compiled into the glTF fuzz target
  libopenexr-dev openexr   # EXR through the C API; exrheader for tests
  libspng-dev              # PNG (images out, and glTF PNG textures in)
  libturbojpeg0-dev        # glTF JPEG textures (not stb_image: see texture.c)
  libjansson-dev           # JSON (stats, jobs)
  libmicrohttpd-dev        # the daemon's HTTP
  libhiredis-dev           # the farm queue
  libcurl4-openssl-dev     # lumatrix submit/jobs/workers: HTTPS, proxies, redirects, keep-alive
  redis-server             # the farm's engine; tests start their own on loopback
  nginx-light              # deploy/nginx/lumatrix.conf: a test runs it in front of two api nodes
  libegl-dev libgl-dev libopengl-dev libosmesa6-dev libegl-mesa0 libgl1-mesa-dri mesa-common-dev
  libopenblas-dev          # clustering's dense products
  curl bc                  # bench/daemon.sh; the container's HEALTHCHECK
)
TEST_PKGS=(
  assimp-testmodels        # real third-party glTF models for the loader tests
  draco                    # draco_encoder: the Draco test compresses its own quad
  chromium                 # the daemon's browser test (headless, driven by playwright-core)
  bear                     # make compdb: compile_commands.json for editors
)
RUNTIME_ONLY=0
case "${LUMATRIX_DEPS:-all}" in
  all) PKGS+=("${TEST_PKGS[@]}") ;;
  runtime) RUNTIME_ONLY=1 ;;
  *) echo "install-deps: LUMATRIX_DEPS=$LUMATRIX_DEPS: expected all or runtime" >&2; exit 2 ;;
esac
# node and npm for the browser test; a nodesource nodejs already carries npm
if [ "$RUNTIME_ONLY" -eq 0 ]; then
  command -v node >/dev/null 2>&1 || PKGS+=(nodejs)
  command -v npm >/dev/null 2>&1 || PKGS+=(npm)
fi

# The tests' npm packages: the browser test's (pinned in tests/browser/package-lock.json)
# and the glTF validator.
browser_modules() {
  local dir
  [ "$RUNTIME_ONLY" -eq 0 ] || return 0
  dir="$(cd "$(dirname "$0")/.." && pwd)/tests/browser"
  if [ ! -d "$dir/node_modules/playwright-core" ]; then
    echo "install-deps: npm ci in tests/browser" >&2
    npm ci --prefix "$dir" --no-audit --no-fund >&2
  fi
  # Khronos's glTF validator for tests/test_gltf_validator.c (pinned in
  # tests/gltf-validator/package-lock.json)
  dir="$(cd "$(dirname "$0")/.." && pwd)/tests/gltf-validator"
  if [ ! -d "$dir/node_modules/gltf-validator" ]; then
    echo "install-deps: npm ci in tests/gltf-validator" >&2
    npm ci --prefix "$dir" --no-audit --no-fund >&2
  fi
}

missing=()
for p in "${PKGS[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if [ ${#missing[@]} -eq 0 ]; then
  browser_modules
  exit 0
fi

echo "install-deps: installing ${missing[*]}" >&2
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
$SUDO apt-get update
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y --no-install-recommends "${missing[@]}"
browser_modules
