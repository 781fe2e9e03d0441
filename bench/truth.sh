#!/usr/bin/env bash
# bench/truth.sh -- error against the converged path tracer (issue 37,
# item 3): for each scene, a converged `--method pathtrace` image (its own
# estimate under TRUTH_ERR, default 0.3 %), then the VPL renders before and
# after each step that removes a measured cause of the gap -- the particle
# paths' 8-hit limit (--bounces 1024: Russian roulette alone), the VPL
# set's noise (--fresh-vpls 1: a new set every pass), the clamp
# (--compensate N: its residual re-estimated by bounce rays) -- each with
# its relative RMS error against the truth (lumatrix compare) and its CPU
# seconds (user + sys of the render's process), and the path tracer's own
# error after its first passes (the CPU time it needs for 5 %, 3 %, 2 %).
#   bash bench/truth.sh [BUILD] [W H] [SCENE...]
# STEPS="base bounces fresh comp dmin mrcs pt" picks the rows (default all;
# dmin only with DMIN_LOW=D: the fresh, compensated reference at dmin D);
# VPLS=N the reference's VPLs (100000).
# Figures: bench/TUNING.md, "Against the path tracer".
set -euo pipefail
cd "$(dirname "$0")/.."
B=${1:-build}
W=${2:-160}; H=${3:-120}
shift $(( $# < 3 ? $# : 3 )) || true
SCENES=${*:-cornell temple}
STEPS=${STEPS:-base bounces fresh comp dmin mrcs pt}
TRUTH_ERR=${TRUTH_ERR:-0.003}
TRUTH_LIMIT=${TRUTH_LIMIT:-1200}
OUT=$B/bench-out/truth
mkdir -p "$OUT"
L=$B/lumatrix
has() { [[ " $STEPS " == *" $1 "* ]]; }

# run LABEL ARGS...: one render of $s, its error against $truth and its CPU s
run() {
  local label=$1
  shift
  /usr/bin/time -f "%U %S" -o "$OUT/cpu" "$L" render "$s" --width "$W" --height "$H" -q "$@" \
    -o "$OUT/img.exr"
  local cpu err
  cpu=$(awk '{ printf "%.1f", $1 + $2 }' "$OUT/cpu")
  err=$("$L" compare "$OUT/img.exr" "$truth")
  printf "%-58s %7.2f %%  %8s CPU s\n" "$label" "$(awk -v e="$err" 'BEGIN { print 100 * e }')" "$cpu"
}

for s in $SCENES; do
  truth=$OUT/$s-$W-$H-pt.exr
  echo "== $s ${W}x$H"
  if [[ ! -f $truth ]]; then
    /usr/bin/time -f "%U %S" -o "$OUT/cpu" "$L" render "$s" --width "$W" --height "$H" -q \
      --method pathtrace --paths 16 --target-error "$TRUTH_ERR" --time-limit "$TRUTH_LIMIT" \
      --stats "$OUT/$s-pt.json" -o "$truth"
    echo "truth: pathtrace to an estimated $TRUTH_ERR, $(awk '{ printf "%.1f", $1 + $2 }' "$OUT/cpu") CPU s," \
      "$(jq -r '"\(.passes // .stats.passes) passes, estimated \(.estimated_error)"' "$OUT/$s-pt.json" 2>/dev/null || echo '?')"
  fi
  V=${VPLS:-100000}
  if has base; then
    run "reference $V VPLs (8 bounces, the scene's dmin)" --method reference --vpls "$V"
  fi
  if has bounces; then
    run "reference $V, bounces 1024 (roulette alone)" --method reference --vpls "$V" --bounces 1024
  fi
  if has fresh; then
    for n in 4 16; do
      run "reference $((V / 4)) x $n fresh sets, bounces 1024" --method reference \
        --vpls $((V / 4)) --bounces 1024 --fresh-vpls 1 --passes $n
    done
  fi
  if has comp; then
    for c in 4 16; do
      run "reference $((V / 4)) x 16 fresh, bounces 1024, compensate $c" --method reference \
        --vpls $((V / 4)) --bounces 1024 --fresh-vpls 1 --passes 16 --compensate $c
    done
  fi
  if has dmin && [[ -n ${DMIN_LOW:-} ]]; then
    run "reference $((V / 4)) x 16 fresh, bounces 1024, dmin $DMIN_LOW" --method reference \
      --vpls $((V / 4)) --bounces 1024 --fresh-vpls 1 --passes 16 --dmin "$DMIN_LOW"
    run "reference $((V / 4)) x 16 fresh, bounces 1024, dmin $DMIN_LOW, compensate 16" \
      --method reference --vpls $((V / 4)) --bounces 1024 --fresh-vpls 1 --passes 16 \
      --dmin "$DMIN_LOW" --compensate 16
  fi
  if has mrcs; then
    run "mrcs target 0.02 (defaults)" --target-error 0.02
    run "mrcs target 0.02, bounces 1024, compensate 4" --target-error 0.02 --bounces 1024 \
      --compensate 4
    run "importance 2000 x 16 fresh sets of $((V / 4)), bounces 1024, compensate 4" \
      --method importance --columns 2000 --vpls $((V / 4)) --bounces 1024 --fresh-vpls 1 \
      --passes 16 --compensate 4
  fi
  if has pt; then
    for n in 1 2 4 8 16; do
      run "pathtrace $n x 16 paths" --method pathtrace --paths 16 --passes $n --seed 7
    done
  fi
done
