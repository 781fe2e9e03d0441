#!/usr/bin/env bash
# bench/error_budget.sh -- which first-pass budget (rows, columns) reaches
# a given error soonest with passes (issue 24: the automatic budget's
# rule).  For each scene and (rows, columns) of a grid, one MRCS render of
# P passes (4); from it the CPU time (user + system: this machine is
# shared, wall time moves 2-10x with the load, CPU time much less) split
# into the setup (VPLs to clustering) and the passes by the stats' wall
# shares, the true error against the reference of the same VPLs, and the
# error estimate.  Since a mean of independent passes has variance falling
# as 1 / passes, the passes to reach error e are P (err / e)^2 (at least
# 4, the target's minimum), so the CPU time to e is
#     setup + pass * max(4, P (err / e)^2).
#   bash bench/error_budget.sh [BUILD] [W H VPLS P] [SCENE...]
# ROWS and COLS (environment) set the grid.  Figures: bench/TUNING.md,
# "Automatic budget".
# PILOT=E (environment): instead of the grid, the automatic budget's pilot
# against its first guess at target E: bench_budget (the truth at random
# pixels, the reference's time from 1 % of its columns; SEEDS seeds, 2)
# with the budget automatic, then with the first guess's rows and columns
# given (no pilot).  P is unused there.
set -euo pipefail
cd "$(dirname "$0")/.."
B=${1:-build}
W=${2:-96}; H=${3:-72}; V=${4:-10000}; P=${5:-4}
shift $(( $# < 5 ? $# : 5 )) || true
SCENES=${*:-cornell glossy temple trees grandcentral}
if [ -n "${PILOT:-}" ]; then
  # the first guess (budget.c, lm_budget_auto)
  read -r r0 c0 < <(python3 -c "
t = $PILOT; c = round(min(4000, max(150, 900 * (0.01 / t) ** (2 / 3))))
print(round(min(600, max(100, c / 3))), c)")
  for s in $SCENES; do
    echo "== $s ${W}x$H, $V VPLs, target $PILOT: automatic (pilot)"
    $B/bench/bench_budget "$s" --width "$W" --height "$H" --vpls "$V" --target-error "$PILOT" \
      --seeds "${SEEDS:-2}" --pixels "${PIXELS:-2048}"
    echo "== $s ${W}x$H, $V VPLs, target $PILOT: first guess $r0+$c0 given"
    $B/bench/bench_budget "$s" --width "$W" --height "$H" --vpls "$V" --target-error "$PILOT" \
      --seeds "${SEEDS:-2}" --pixels "${PIXELS:-2048}" --rows "$r0" --columns "$c0"
  done
  exit 0
fi
ROWS=${ROWS:-"100 300 600"}
COLS=${COLS:-"300 900 1800"}
OUT=$B/bench-out/error_budget
mkdir -p "$OUT"
# uncompressed EXR: a ZIP round trip of some images reads back NaNs here
common="--vpls $V --width $W --height $H --visibility raytrace --quiet --compression none"
printf '%-13s %5s %6s %8s %8s %8s %9s %9s %9s %9s\n' scene rows cols cpu setup pass true estimate cpu_to_2% cpu_to_1%
for s in $SCENES; do
  ref=$OUT/$s-$W-$V-ref.exr
  [ -f "$ref" ] || /usr/bin/time -o "$ref.time" -f "%U %S" \
    $B/lumatrix render "$s" --method reference $common -o "$ref"
  [ -f "$ref.time" ] && echo "$s reference cpu $(awk '{print $1 + $2}' "$ref.time") s"
  for r in $ROWS; do
    for c in $COLS; do
      o=$OUT/$s-$r-$c
      /usr/bin/time -o "$o.time" -f "%U %S" $B/lumatrix render "$s" --method mrcs --rows "$r" \
        --columns "$c" --passes "$P" $common -o "$o.exr" --stats "$o.json"
      true_err=$($B/lumatrix compare "$o.exr" "$ref")
      python3 - "$o.json" "$s" "$r" "$c" "$true_err" "$o.time" "$P" <<'EOF'
import json, sys
j = json.load(open(sys.argv[1]))
e = j.get("estimated_error")
P = int(sys.argv[7])
cpu = sum(float(x) for x in open(sys.argv[6]).read().split()[:2])
sec = j["seconds"]
wall = sec["render_total"] + sec["load"] + sec["bvh"]
share = sec["columns"] / wall
setup, per = cpu * (1 - share), cpu * share / P
t = float(sys.argv[5])
def to(x):
    return setup + per * max(4, P * (t / x) ** 2)
print("%-13s %5s %6s %8.2f %8.2f %8.3f %9.5f %9s %9.1f %9.1f" % (sys.argv[2], sys.argv[3],
      sys.argv[4], cpu, setup, per, t, "%.5f" % e if e is not None else "-", to(0.02), to(0.01)))
EOF
    done
  done
done
