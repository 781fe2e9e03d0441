#!/usr/bin/env bash
# bench/completion.sh -- matrix completion (issue 36) at equal CPU time
# against MRCS with the automatic budget, LightSlice and lightcuts
# (bench_completion, exact truth at 2048 random pixels).
#   bash bench/completion.sh [BUILD] [table|pictures|bias|all]
# table:    temple, grandcentral, glossy, cornell at 640x480, 100k VPLs
#           (grandcentral's MRCS cut at 1/50 of its reference's CPU time,
#           the issue's budget there: it does not stop at 5 % within reach).
# pictures: temple and grandcentral at 320x240, 30k VPLs: a full reference
#           each (lumatrix render --method reference, the same VPLs), then
#           bench_completion with --ref (the 2048-pixel truth cross-checked
#           against the full image) and --save: the equal-time images
#           (MRCS and completion only; grandcentral's MRCS cut at 1/10 of
#           its reference: at 1/50 it has no image yet at this size).
#           PNGs to docs/img/i36-SCENE-{ref,mrcs,completion}.png (where the
#           equal-time image is of finished passes: bench_completion scores
#           and saves no unfinished pass as the method's).
# bias:     temple 640x480, 100k VPLs: one pass of MRCS (189 rows, 1000
#           columns) and of completion at each sampled fraction, the same
#           representatives.
# Figures and the sizes used on the 2-core VM: bench/TUNING.md ("Matrix
# completion").
set -euo pipefail
cd "$(dirname "$0")/.."
B=${1:-build}
WHAT=${2:-all}
OUT=$B/bench-out/completion
mkdir -p "$OUT"
BC=$B/bench/bench_completion
if [ "$WHAT" = table ] || [ "$WHAT" = all ]; then
  for s in "temple 0.02 0" "grandcentral 0.05 0.02" "glossy 0.02 0" "cornell 0.02 0"; do
    set -- $s
    $BC $1 --width 640 --height 480 --vpls 100000 --target-error $2 --mrcs-cap-share $3 \
      --fractions 0.05 --col-factor 1 --ref-fraction 0.005 | tee "$OUT/$1-640.txt"
  done
fi
if [ "$WHAT" = pictures ] || [ "$WHAT" = all ]; then
  for s in "temple 0.02 0" "grandcentral 0.05 0.1"; do
    set -- $s
    ref=$OUT/$1-320-ref.exr
    [ -f "$ref" ] || $B/lumatrix render $1 --width 320 --height 240 --vpls 30000 \
      --method reference --visibility raytrace --quiet -o "$ref" -o "$OUT/$1-320-ref.png"
    mkdir -p "$OUT/png"
    $BC $1 --width 320 --height 240 --vpls 30000 --target-error $2 --mrcs-cap-share $3 \
      --fractions 0.05 --col-factor 1 --skip-lightslice --skip-lightcuts \
      --ref "$ref" --save "$OUT/png" | tee "$OUT/$1-320.txt"
    cp "$OUT/$1-320-ref.png" docs/img/i36-$1-ref.png
    # an image of no finished pass is saved as ...-unfinished.png: not copied
    for m in mrcs:mrcs completion-0.05:completion; do
      if [ -f "$OUT/png/$1-${m%%:*}.png" ]; then
        cp "$OUT/png/$1-${m%%:*}.png" "docs/img/i36-$1-${m#*:}.png"
      else
        echo "completion.sh: $1 ${m%%:*}: no finished pass by the equal time, docs/img/i36-$1-${m#*:}.png left as it was"
      fi
    done
  done
fi
if [ "$WHAT" = bias ] || [ "$WHAT" = all ]; then
  $BC temple --width 640 --height 480 --vpls 100000 --rows 189 --columns 1000 \
    --bias 0.02,0.05,0.15,0.4,1 --ref-fraction 0.005 | tee "$OUT/temple-bias.txt"
fi
