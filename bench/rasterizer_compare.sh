#!/usr/bin/env bash
# bench/rasterizer_compare.sh [BUILD] [MODEL.gltf] -- one glTF model
# through a rasterizer that implements the glTF material model (three.js
# r170: GLTFLoader + MeshStandardMaterial, in headless Chromium with
# software WebGL) and through Lumatrix, from the same file: the model on a
# grey ground with one camera and one KHR_lights_punctual directional
# light added (bench/rasterizer/make_scene.js), so both read the same
# camera and the same light.  Writes docs/img/i34-raster-three.png,
# i34-raster-lumatrix.png and i34-raster-side-by-side.png and prints the
# mean 8-bit value of a few regions of each.  A look, not a numeric match:
# three.js has no indirect light (the shadow and the faces turned from the
# light get only what the light gives them directly), Lumatrix adds the
# bounces.  Needs bench/rasterizer/node_modules (npm ci there: three,
# playwright-core) and /usr/bin/chromium; not part of make test.
# Environment: W, H (480x360), OUT (build/bench-out/rasterizer).
set -euo pipefail
B=${1:-build}
MODEL=${2:-/usr/share/assimp/models/glTF2/BoxTextured-glTF/BoxTextured.gltf}
W=${W:-480}; H=${H:-360}
OUT=${OUT:-build/bench-out/rasterizer}
HERE=$(cd "$(dirname "$0")" && pwd)
IMG="$HERE/../docs/img"
[ -d "$HERE/rasterizer/node_modules/three" ] || (cd "$HERE/rasterizer" && npm ci --no-audit --no-fund)
mkdir -p "$OUT"
node "$HERE/rasterizer/make_scene.js" "$MODEL" "$OUT/scene" "$W" "$H"
"$B/lumatrix" render "$OUT/scene/scene.gltf" --width "$W" --height "$H" --default-light off \
	--seed 1 -q -o "$OUT/lumatrix.png" --stats "$OUT/lumatrix.json"
node "$HERE/rasterizer/three_render.js" "$OUT/scene/scene.gltf" "$OUT/three.png" "$W" "$H" \
	"$OUT/lumatrix.png" "$OUT/side.png" | tee "$OUT/regions.txt"
cp "$OUT/three.png" "$IMG/i34-raster-three.png"
cp "$OUT/lumatrix.png" "$IMG/i34-raster-lumatrix.png"
cp "$OUT/side.png" "$IMG/i34-raster-side-by-side.png"
