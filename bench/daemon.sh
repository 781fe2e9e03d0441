#!/usr/bin/env bash
# daemon.sh -- lumatrixd benchmarks over loopback HTTP (curl):
#   1. POST to the first progressive image on a resident Cornell box
#   2. the daemon's POST-to-final time against the CLI's wall time, same job
#   3. throughput and latency with 8 concurrent clients on small jobs
# usage: bench/daemon.sh [BUILD_DIR] [JOB_JSON_EXTRA]
#   BUILD_DIR defaults to build; JOB_JSON_EXTRA (e.g. '"vpls":20000') is
#   added to the big job.  Prints one line per figure.
set -euo pipefail
cd "$(dirname "$0")/.."
B=${1:-build}
EXTRA=${2:-'"vpls":20000,"visibility":"raytrace"'}
PORT=$((20000 + RANDOM % 20000))
URL=http://127.0.0.1:$PORT
LOG=$(mktemp)
"$B/lumatrixd" --listen 127.0.0.1:$PORT --render-threads 2 2>"$LOG" &
PID=$!
trap 'kill $PID 2>/dev/null; rm -f "$LOG"' EXIT
for _ in $(seq 100); do curl -sf $URL/healthz >/dev/null && break; sleep 0.1; done
now() { date +%s.%N; }
id_of() { sed -n 's/.*"id":"\([^"]*\)".*/\1/p' | head -1; }
# waits for the final image of job $1, long-polling version by version
wait_final() {
  local v=0 h
  while :; do
    h=$(curl -s -o /dev/null -D - "$URL/v1/jobs/$1/image.png?after=$v&timeout=30")
    v=$(echo "$h" | tr -d '\r' | sed -n 's/^X-Image-Version: //p')
    echo "$h" | grep -qi '^X-Image-Final: 1' && return 0
    curl -s "$URL/v1/jobs/$1" | grep -q '"state":"\(failed\|cancelled\)"' && return 1
    v=${v:-0}
  done
}
post() { curl -s -X POST -d "$1" $URL/v1/jobs | id_of; }

# make the scene, its BVH and the render threads' oracles resident
J=$(post '{"scene":"cornell","method":"mrcs","width":64,"height":64,"vpls":2000,"rows":50,"columns":100,"visibility":"raytrace"}')
wait_final "$J"

BIG="{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":512,\"height\":512,\"seed\":1,$EXTRA}"
t0=$(now); J=$(post "$BIG")
curl -s -o /dev/null "$URL/v1/jobs/$J/image.png?after=0&timeout=120"
t1=$(now)
wait_final "$J"; t2=$(now)
echo "first progressive image (cornell 512x512 mrcs, $EXTRA): $(echo "$t1 - $t0" | bc) s"
echo "daemon POST to final image: $(echo "$t2 - $t0" | bc) s"
curl -s "$URL/v1/jobs/$J" | sed 's/.*"seconds":\({[^}]*}\).*/  daemon stages: \1/'; echo
# the CLI, same job
ARGS=$(echo "$EXTRA" | sed 's/"\([a-z_]*\)":"\?\([^",]*\)"\?/--\1 \2/g; s/,/ /g; s/_/-/g')
t0=$(now)
"$B/lumatrix" render cornell --method mrcs --width 512 --height 512 --seed 1 $ARGS -o /tmp/bench_cli.exr --quiet
t1=$(now)
echo "CLI wall time (process start to EXR written): $(echo "$t1 - $t0" | bc) s"

# 8 concurrent clients, 4 small jobs each
SMALL='{"scene":"cornell","method":"mrcs","width":64,"height":64,"vpls":2000,"rows":50,"columns":100,"visibility":"raytrace"'
LAT=$(mktemp)
t0=$(now)
for c in $(seq 8); do
  ( for k in $(seq 4); do
      s=$(now); j=$(post "$SMALL,\"seed\":$((c * 10 + k))}"); wait_final "$j"; e=$(now)
      echo "$(echo "$e - $s" | bc)" >> "$LAT"
    done ) &
done
wait $(jobs -p | grep -v "^$PID$") 2>/dev/null || true
t1=$(now)
n=$(wc -l < "$LAT")
echo "8 clients x 4 small jobs (64x64 mrcs raytrace, 2000 VPLs): $n jobs in $(echo "$t1 - $t0" | bc) s = $(echo "scale=2; $n / ($t1 - $t0)" | bc) jobs/s"
sort -n "$LAT" | awk '{a[NR]=$1} END {printf "  latency: median %.3f s, p90 %.3f s, max %.3f s\n", a[int((NR+1)/2)], a[int(NR*0.9+0.5)], a[NR]}'
rm -f "$LAT"
