#!/usr/bin/env bash
# bench/run.sh -- `make bench`: the benchmarks, printed as tables.
#   bash bench/run.sh [--quick]
# Figures depend on the machine; the script prints it first.  Long:
# the Cornell reference at 256x256 with 10k VPLs takes over a minute on
# 2 cores with llvmpipe.  --quick skips the long renders.
set -euo pipefail
cd "$(dirname "$0")/.."
B=${BUILD:-build}
QUICK=0
[ "${1:-}" = "--quick" ] && QUICK=1
OUT=$B/bench-out
mkdir -p "$OUT"

echo "== machine"
echo "cpu: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ //'), $(nproc) cores"

echo "== oracles: time per column and per row (bench_oracle)"
$B/bench/bench_oracle cornell 256 256 10000
$B/bench/bench_oracle /usr/share/assimp/models/glTF2/2CylinderEngine-glTF-Binary/2CylinderEngine.glb 512 512 100000

echo "== shadow rays: the oracle against Embree's best rate on the same rays (bench_rays)"
$B/bench/bench_rays temple $([ $QUICK = 1 ] && echo --quick)

echo "== clustering: 100k VPLs x 300 rows x 900 clusters (bench_cluster)"
$B/bench/bench_cluster 100000 300 900

if [ $QUICK = 0 ]; then
  echo "== Cornell box 256x256, 10k VPLs: reference vs MRCS vs importance (shadowmap)"
  $B/lumatrix render cornell --vpls 10000 --width 256 --height 256 --quiet \
    -o $OUT/cornell-ref.exr -o $OUT/cornell-ref.png --stats $OUT/cornell-ref.json
  for rc in "100 300" "300 900"; do
    set -- $rc
    $B/lumatrix render cornell --vpls 10000 --width 256 --height 256 --quiet --method mrcs \
      --rows $1 --columns $2 -o $OUT/cornell-mrcs-$1-$2.exr --stats $OUT/cornell-mrcs-$1-$2.json
    err=$($B/lumatrix compare $OUT/cornell-mrcs-$1-$2.exr $OUT/cornell-ref.exr)
    echo "mrcs rows $1 columns $2: error $err, $(grep -m1 render_total $OUT/cornell-mrcs-$1-$2.json)"
  done
  echo "reference: $(grep -m1 render_total $OUT/cornell-ref.json)"
fi
if [ $QUICK = 0 ]; then
  echo "== matrix completion against mrcs, lightslice, lightcuts at equal CPU time (bench/completion.sh)"
  bash bench/completion.sh "$B"
fi
if [ $QUICK = 0 ]; then
  echo "== against the path tracer: each step's error (bench/truth.sh)"
  bash bench/truth.sh "$B"
fi
echo "== against Cycles on the Cornell box (bench/cycles.sh; skips without Blender)"
bash bench/cycles.sh "$B"
echo "== lumatrixd: first image, overhead against the CLI, 8 concurrent clients (bench/daemon.sh)"
bash bench/daemon.sh "$B"

if [ -x $B/bench/bench_table ]; then
  echo "== scenes x methods"
  # Full mode: references over an hour (estimated from their first 1 %) are
  # skipped and marked "no reference"; cached ones are reused.
  # Three method seeds per configuration: single MRCS errors are heavy-tailed.
  $B/bench/bench_table $([ $QUICK = 1 ] && echo --quick || echo --max-reference-seconds 3600) \
    --method-seeds 3 --out $OUT
fi
