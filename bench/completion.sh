#!/usr/bin/env bash
# bench/completion.sh -- matrix completion (issue 36) at equal CPU time
# against MRCS with the automatic budget, LightSlice and lightcuts
# (bench_completion, exact truth at 2048 random pixels), and the pictures
# of docs/img/ (completion-*.png): each scene's reference, MRCS with a
# target error and completion given MRCS's wall seconds as its time limit.
#   bash bench/completion.sh [BUILD] [pictures]
# Figures and the sizes used on the 2-core VM: bench/TUNING.md ("Matrix
# completion").
set -euo pipefail
cd "$(dirname "$0")/.."
B=${1:-build}
OUT=$B/bench-out/completion
mkdir -p "$OUT"
if [ "${2:-}" != pictures ]; then
  for s in "temple 0.02" "grandcentral 0.05" "glossy 0.02" "cornell 0.02"; do
    set -- $s
    $B/bench/bench_completion $1 --width 320 --height 240 --vpls 30000 --target-error $2 \
      --fractions 0.1,0.3 --col-factor 1
  done
fi
# Pictures: 160x120, 10k VPLs (references of a few CPU minutes here).
for s in "temple 0.02" "grandcentral 0.05"; do
  set -- $s
  L="$B/lumatrix render $1 --width 160 --height 120 --vpls 10000 --visibility raytrace --quiet"
  [ -f "$OUT/$1-ref.exr" ] || $L -o "$OUT/$1-ref.exr" -o "$OUT/$1-ref.png"
  $L --method mrcs --target-error $2 -o "$OUT/$1-mrcs.exr" -o "$OUT/$1-mrcs.png" \
    --stats "$OUT/$1-mrcs.json"
  t=$(python3 -c "import json; print(json.load(open('$OUT/$1-mrcs.json'))['seconds']['render_total'])" 2>/dev/null ||
      grep -m1 render_total "$OUT/$1-mrcs.json" | tr -dc '0-9.')
  $L --method completion --time-limit "$t" -o "$OUT/$1-completion.exr" \
    -o "$OUT/$1-completion.png" --stats "$OUT/$1-completion.json"
  for m in mrcs completion; do
    echo "$1 $m (time limit ${t} s for completion): error $($B/lumatrix compare "$OUT/$1-$m.exr" "$OUT/$1-ref.exr")"
  done
done
