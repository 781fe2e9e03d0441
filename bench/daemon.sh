#!/usr/bin/env bash
# daemon.sh -- lumatrixd benchmarks over loopback HTTP (curl):
#   1. POST to the first progressive image on a resident Cornell box
#   2. the daemon's POST-to-final time against the CLI's wall time, same job
#   3. throughput and latency with 8 concurrent clients on small jobs
#   4. one render context: 4 MRCS jobs submitted at once, with one job
#      thread (each job holds the context through its clustering) and with
#      two (a job clusters while another renders); time to the last image.
#      Run twice: as is (llvmpipe and the clustering both take every core,
#      so on a CPU-only machine overlapping them gains little), and with
#      llvmpipe and the job's CPU work on one core each (LP_NUM_THREADS=1,
#      --threads 1): a stand-in for a GPU beside the CPU.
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

# 4. clustering beside rendering: one context, 1 vs 2 job threads
OVER='{"scene":"cornell","method":"mrcs","width":256,"height":256,"vpls":50000,"rows":300,"columns":900,"cube_size":128'
batch() {
  local port=$((PORT + $1 + 1 + ${#2})) log t0 t1 ids=() st
  log=$(mktemp)
  env $2 "$B/lumatrixd" --listen 127.0.0.1:$port --render-threads 1 --job-threads "$1" $3 2>"$log" &
  local pid=$!
  for _ in $(seq 100); do curl -sf http://127.0.0.1:$port/healthz >/dev/null && break; sleep 0.1; done
  # resident scene, VPLs and oracle first
  local w; w=$(curl -s -X POST -d "$OVER,\"seed\":1}" http://127.0.0.1:$port/v1/jobs | id_of)
  until curl -s http://127.0.0.1:$port/v1/jobs/$w | grep -q '"state":"done"'; do sleep 0.5; done
  t0=$(now)
  for k in 1 2 3 4; do
    ids+=("$(curl -s -X POST -d "$OVER,\"seed\":1}" http://127.0.0.1:$port/v1/jobs | id_of)")
  done
  for j in "${ids[@]}"; do
    until st=$(curl -s http://127.0.0.1:$port/v1/jobs/$j); echo "$st" | grep -q '"state":"\(done\|failed\|cancelled\)"'; do sleep 0.25; done
  done
  t1=$(now)
  local wait_s; wait_s=$(curl -s http://127.0.0.1:$port/metrics | sed -n 's/^lumatrix_render_wait_seconds_total //p')
  kill $pid; wait $pid 2>/dev/null || true; rm -f "$log"
  echo "4 jobs (cornell 256x256 mrcs shadowmap, 50k VPLs, 300+900), 1 context, $1 job thread(s)${2:+, $2 $3}: $(echo "$t1 - $t0" | bc) s (jobs waited $wait_s s for the context)"
}
batch 1 "" ""
batch 2 "" ""
batch 1 LP_NUM_THREADS=1 "--threads 1"
batch 2 LP_NUM_THREADS=1 "--threads 1"
