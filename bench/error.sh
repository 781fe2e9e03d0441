#!/usr/bin/env bash
# bench/error.sh -- time to 5 %, 2 % and 1 % true error (issue 24): for
# each scene, (a) MRCS 300 + 900 with passes until the estimate says 1 %
# (the target's margin included) or the wall limit, (b) the automatic
# budget (renderer/budget.c) with passes, once per level with that level
# as the target (the budget depends on it: read each run's own level);
# and the reference, for the speedup at 2 %; (c) the same as (b) with
# row/column alternation (renderer/alternate.c), so (c) against (b) is
# what alternation changes.  Times are CPU seconds of the render's process
# (bench_error.c: wall time moves with the machine's other load).
#   bash bench/error.sh [BUILD] [W H VPLS SEEDS LIMIT] [SCENE...]
# COLS="a b c a+" picks the columns to run (default "a b c"); a+ is (a)
# with alternation, from 300 + 900.
# Figures: bench/TUNING.md, "Time to an error".
set -euo pipefail
cd "$(dirname "$0")/.."
B=${1:-build}
W=${2:-96}; H=${3:-72}; V=${4:-10000}; K=${5:-3}; L=${6:-900}
shift $(( $# < 6 ? $# : 6 )) || true
SCENES=${*:-cornell glossy temple trees grandcentral}
OUT=$B/bench-out/error
mkdir -p "$OUT"
COLS=${COLS:-a b c}
has() { [[ " $COLS " == *" $1 "* ]]; }
common="--width $W --height $H --vpls $V --seeds $K --limit $L"
for s in $SCENES; do
  ref=$OUT/$s-$W-$H-$V-ref.exr
  echo "== $s ${W}x$H, $V VPLs, $K seeds"
  if has a; then
    echo "-- (a) 300 + 900 and passes"
    $B/bench/bench_error "$s" $common --target-error 0.01 --rows 300 --columns 900 --ref "$ref"
  fi
  if has a+; then
    echo "-- (a+) 300 + 900 and alternation"
    $B/bench/bench_error "$s" $common --target-error 0.01 --rows 300 --columns 900 --ref "$ref" --alternate
  fi
  for t in 0.05 0.02 0.01; do
    has b || break
    echo "-- (b) automatic budget and passes, target $t"
    $B/bench/bench_error "$s" $common --target-error $t --ref "$ref"
  done
  for t in 0.05 0.02 0.01; do
    has c || break
    echo "-- (c) automatic budget and alternation, target $t"
    $B/bench/bench_error "$s" $common --target-error $t --ref "$ref" --alternate
  done
done
