#!/usr/bin/env bash
# bench/cycles.sh -- Lumatrix against Blender's Cycles on the Cornell box
# (issue 37, item 5), in one run: Blender (-b, Debian's) builds the scene
# through its Python API from the same glTF (build/scenes/cornell.glb:
# geometry, the emissive light, Lambertian materials: each Principled BSDF
# set to specular 0, roughness 1, metallic 0), renders it with Cycles on
# the CPU at rising sample counts and once converged; Lumatrix renders its
# path tracer converged and MRCS at rising targets.  Each renderer's
# CPU seconds to 5 %, 3 % and 2 % relative RMS error of its own converged
# path-traced image are printed as one table, and the two converged
# images' ratio of means (the units check) and their error after that
# scale.
#   bash bench/cycles.sh [BUILD] [W H]
# Without Blender it prints one skip line with the reason and exits 0;
# the set-up step (deploy/install-deps.sh) does not install Blender.
# Figures: bench/TUNING.md, "Against Cycles".
set -euo pipefail
cd "$(dirname "$0")/.."
B=${1:-build}
W=${2:-160}; H=${3:-120}
BLENDER=${BLENDER:-blender}
if ! command -v "$BLENDER" > /dev/null 2>&1; then
  echo "cycles: skipped: '$BLENDER' is not installed (Debian's blender package; the set-up step does not install it)"
  exit 0
fi
OUT=$B/bench-out/cycles
mkdir -p "$OUT"
L=$B/lumatrix
GLB=$PWD/$B/scenes/cornell.glb
cpu() { awk '{ printf "%.1f", $1 + $2 }' "$OUT/cpu"; }
pct() { awk -v e="$1" 'BEGIN { printf "%.2f", 100 * e }'; }

cat > "$OUT/cycles.py" <<'EOF'
import sys
import numpy
if not hasattr(numpy, "bool"):
    numpy.bool = bool  # Debian's glTF importer under numpy 1.24
import bpy
glb, out, w, h, samples = sys.argv[sys.argv.index("--") + 1:]
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.gltf(filepath=glb)
for m in bpy.data.materials:
    if m.use_nodes:
        for n in m.node_tree.nodes:
            if n.type == "BSDF_PRINCIPLED":
                n.inputs["Metallic"].default_value = 0.0
                n.inputs["Roughness"].default_value = 1.0
                n.inputs["Specular"].default_value = 0.0
sc = bpy.context.scene
cams = [o for o in sc.objects if o.type == "CAMERA"]
if cams:
    sc.camera = cams[0]
sc.render.engine = "CYCLES"
sc.cycles.device = "CPU"
sc.cycles.samples = int(samples)
sc.cycles.use_denoising = False
sc.cycles.use_adaptive_sampling = False
sc.cycles.max_bounces = 1024
sc.cycles.diffuse_bounces = 1024
sc.cycles.sample_clamp_direct = 0.0
sc.cycles.sample_clamp_indirect = 0.0
sc.view_settings.view_transform = "Standard"
sc.render.resolution_x, sc.render.resolution_y = int(w), int(h)
sc.render.resolution_percentage = 100
sc.render.image_settings.file_format = "OPEN_EXR"
sc.render.image_settings.color_depth = "32"
sc.render.filepath = out
bpy.ops.render.render(write_still=True)
EOF

cycles() { # SAMPLES OUT.exr: one Cycles render, CPU seconds in $OUT/cpu
  /usr/bin/time -f "%U %S" -o "$OUT/cpu" "$BLENDER" -b --python "$OUT/cycles.py" -- \
    "$GLB" "$2" "$W" "$H" "$1" > "$OUT/blender.log" 2>&1
}
lumatrix() { # OUT.exr ARGS...: one Lumatrix render, CPU seconds in $OUT/cpu
  local o=$1
  shift
  /usr/bin/time -f "%U %S" -o "$OUT/cpu" "$L" render cornell --width "$W" --height "$H" -q \
    "$@" -o "$o"
}

echo "== Cornell box ${W}x$H: CPU seconds to an error of each renderer's converged path-traced image"
cycles 8192 "$OUT/cycles-truth.exr"
echo "cycles converged: 8192 samples, $(cpu) CPU s"
lumatrix "$OUT/pt-truth.exr" --method pathtrace --paths 16 --target-error 0.003 --time-limit 1800
echo "lumatrix pathtrace converged: $(cpu) CPU s"
ratio=$(python3 - "$OUT/pt-truth.exr" "$OUT/cycles-truth.exr" <<'EOF' 2>/dev/null || echo "?"
import sys, OpenEXR, Imath, array
def mean(p):
    f = OpenEXR.InputFile(p)
    t = Imath.PixelType(Imath.PixelType.FLOAT)
    v = [x for c in "RGB" for x in array.array("f", f.channel(c, t))]
    return sum(v) / len(v)
print("%.4f" % (mean(sys.argv[1]) / mean(sys.argv[2])))
EOF
)
echo "units: mean(lumatrix pathtrace) / mean(cycles) = $ratio (1: identical units); error between the converged images $(pct "$("$L" compare "$OUT/pt-truth.exr" "$OUT/cycles-truth.exr")") %"
declare -A tc tl
for n in 16 32 64 128 256 512 1024 2048; do
  cycles $n "$OUT/c.exr"
  e=$("$L" compare "$OUT/c.exr" "$OUT/cycles-truth.exr")
  echo "cycles $n samples: $(pct "$e") % in $(cpu) CPU s"
  for t in 0.05 0.03 0.02; do
    [[ -z ${tc[$t]:-} ]] && awk -v e="$e" -v t=$t 'BEGIN { exit !(e <= t) }' && tc[$t]=$(cpu)
  done
done
for t in 0.05 0.03 0.02; do
  lumatrix "$OUT/l.exr" --target-error "$t" --bounces 1024 --compensate 4
  e=$("$L" compare "$OUT/l.exr" "$OUT/pt-truth.exr")
  echo "lumatrix mrcs target $t: $(pct "$e") % in $(cpu) CPU s"
  awk -v e="$e" -v t=$t 'BEGIN { exit !(e <= t) }' && tl[$t]=$(cpu)
done
printf "%-10s %14s %14s\n" "error" "cycles CPU s" "lumatrix CPU s"
for t in 0.05 0.03 0.02; do
  printf "%-10s %14s %14s\n" "$(pct $t) %" "${tc[$t]:-not reached}" "${tl[$t]:-not reached}"
done
