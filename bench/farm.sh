#!/usr/bin/env bash
# farm.sh -- the farm (lumatrixd --redis) against the embedded daemon, over
# loopback HTTP (curl), with a scratch redis-server (appendonly, no
# snapshots) on a random port:
#   1. jobs per minute: 20 small MRCS jobs submitted at once, drained by
#      the embedded daemon, by a farm of one api node and 1 worker, and
#      of one api node and 2 workers
#   2. one small job, POST to done, median of 5 after a warm-up: farm
#      (api + 1 worker) against embedded (the farm path's overhead)
#   3. POST to the first image through the farm, resident scene (median
#      of 5): a long-poll ?after=0 sent right after the POST
#   4. one large job (BIG_JSON), POST to done, median of 3 after a warm-up
#      (scene and VPLs resident on every worker): whole on 1 worker, then
#      "split": 4 on 1 worker and on 2 workers
#   5. a frames job (FRAMES_JSON, a per-frame method over a range), POST to
#      done, median of 3 after a warm-up: one task (frames_per_task = the
#      range) on 1 worker, then tasks of 2 frames on 1 and 2 workers, 1 frame
#      and the default (the range in 8 tasks) on 2 workers
# usage: bench/farm.sh [BUILD_DIR] [JOB_JSON] [BIG_JSON]; ONLY_BIG=1 runs section 4 alone,
# ONLY_FRAMES=1 section 5 alone
set -euo pipefail
cd "$(dirname "$0")/.."
B=${1:-build}
JOB=${2:-'{"scene":"cornell","method":"mrcs","width":128,"height":128,"vpls":4000,"rows":100,"columns":200,"visibility":"raytrace"}'}
BIG=${3:-'{"scene":"cornell","method":"mrcs","width":512,"height":512,"vpls":20000,"rows":300,"columns":900,"visibility":"raytrace","seed":7}'}
FRAMES=${FRAMES_JSON:-'{"scene":"anim","method":"mrcs","width":64,"height":48,"spp":1,"vpls":2000,"rows":50,"columns":100,"visibility":"raytrace","frame_start":0,"frame_end":15}'}
SCRATCH=$(mktemp -d)
PIDS=()
cleanup() { for p in "${PIDS[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null; rm -rf "$SCRATCH"; }
trap cleanup EXIT
now() { date +%s.%N; }
port() { echo $((20000 + RANDOM % 20000)); }
id_of() { sed -n 's/.*"id":"\([^"]*\)".*/\1/p' | head -1; }
up() { for _ in $(seq 200); do curl -sf "http://127.0.0.1:$1/healthz" >/dev/null && return; sleep 0.05; done; echo "node on $1 did not start" >&2; exit 1; }
state() { curl -s "http://127.0.0.1:$1/v1/jobs/$2" | sed -n 's/.*"state":"\([a-z]*\)".*/\1/p'; }
wait_done() { while :; do s=$(state "$1" "$2"); case $s in done) return;; failed|cancelled) echo "job $2 $s" >&2; exit 1;; esac; sleep 0.01; done; }
RPORT=$(port)
redis-server --port "$RPORT" --bind 127.0.0.1 --save '' --appendonly yes --dir "$SCRATCH" >"$SCRATCH/redis.log" 2>&1 &
PIDS+=($!)
for _ in $(seq 100); do redis-cli -p "$RPORT" ping >/dev/null 2>&1 && break; sleep 0.05; done
REDIS=redis://127.0.0.1:$RPORT
node() { # role port -> starts it
	if [ "$1" = embedded ]; then "$B/lumatrixd" --listen 127.0.0.1:$2 2>>"$SCRATCH/nodes.log" &
	else "$B/lumatrixd" --listen 127.0.0.1:$2 --redis "$REDIS" --role "$1" 2>>"$SCRATCH/nodes.log" & fi
	PIDS+=($!); up "$2"
}
stop_all_nodes() { for p in "${PIDS[@]:1}"; do kill "$p" 2>/dev/null || true; done; sleep 0.5; PIDS=("${PIDS[0]}"); redis-cli -p "$RPORT" flushall >/dev/null; }
post() { # api-port [seed] -> job id; fails loudly on a refused POST
	local id
	id=$(curl -s -X POST "http://127.0.0.1:$1/v1/jobs" -d "${JOB%\}},\"seed\":${2:-1}}" | id_of)
	[ -n "$id" ] || { echo "POST refused" >&2; exit 1; }
	echo "$id"
}
throughput() { # api-port label
	local ids=() t0 t1
	t0=$(now)
	for i in $(seq 20); do ids+=($(post "$1" "$i")); done
	for id in "${ids[@]}"; do wait_done "$1" "$id"; done
	t1=$(now)
	echo "$2: 20 jobs in $(echo "$t1 - $t0" | bc -l | cut -c1-6) s = $(echo "20 * 60 / ($t1 - $t0)" | bc -l | cut -c1-6) jobs/min"
}
one_job() { # api-port -> median POST-to-done of 5 (after one warm-up)
	local t=() id t0
	id=$(post "$1"); wait_done "$1" "$id"
	for _ in 1 2 3 4 5; do
		t0=$(now); id=$(post "$1"); wait_done "$1" "$id"
		t+=($(echo "$(now) - $t0" | bc -l))
	done
	printf '%s\n' "${t[@]}" | sort -n | sed -n 3p | cut -c1-6
}
first_image() { # api-port -> median POST to first image of 5
	local t=() id t0
	for _ in 1 2 3 4 5; do
		t0=$(now); id=$(post "$1")
		curl -s -o /dev/null "http://127.0.0.1:$1/v1/jobs/$id/image.png?after=0&timeout=30"
		t+=($(echo "$(now) - $t0" | bc -l)); wait_done "$1" "$id"
	done
	printf '%s\n' "${t[@]}" | sort -n | sed -n 3p | cut -c1-6
}
median_post() { # api-port body -> median POST-to-done of 3 (after one warm-up)
	local t=() id t0
	for i in 0 1 2 3; do
		t0=$(now)
		id=$(curl -s -X POST "http://127.0.0.1:$1/v1/jobs" -d "$2" | id_of)
		[ -n "$id" ] || { echo "POST refused: $2" >&2; exit 1; }
		wait_done "$1" "$id"
		[ "$i" = 0 ] || t+=($(echo "$(now) - $t0" | bc -l))
	done
	printf '%s\n' "${t[@]}" | sort -n | sed -n 2p | cut -c1-6
}
big() { # api-port split -> median POST-to-done of 3 (after one warm-up) of BIG in split parts
	median_post "$1" "${BIG%\}},\"split\":$2}"
}
frames() { # api-port frames_per_task (0: the default) -> median POST-to-done of 3 (after one warm-up)
	local body="$FRAMES"
	[ "$2" = 0 ] || body="${FRAMES%\}},\"frames_per_task\":$2}"
	median_post "$1" "$body"
}
if [ -n "${ONLY_FRAMES:-}" ]; then
	A=$(port); W1=$(port); node api "$A"; node worker "$W1"
	F1=$(frames "$A" 100000); F21=$(frames "$A" 2)
	W2=$(port); node worker "$W2"
	F22=$(frames "$A" 2); F12=$(frames "$A" 1); FD2=$(frames "$A" 0)
	echo "frames job $FRAMES (median of 3): one task on 1 worker $F1 s; tasks of 2 frames on 1 worker $F21 s, on 2 workers $F22 s; 1 frame a task on 2 workers $F12 s; default (8 tasks) on 2 workers $FD2 s"
	exit 0
fi
if [ -n "${ONLY_BIG:-}" ]; then
	A=$(port); W1=$(port); node api "$A"; node worker "$W1"
	BIG1=$(big "$A" 1); BIG41=$(big "$A" 4)
	W2=$(port); node worker "$W2"
	BIG42=$(big "$A" 4)
	echo "large job $BIG (median of 3): whole on 1 worker $BIG1 s; split 4 on 1 worker $BIG41 s; split 4 on 2 workers $BIG42 s"
	exit 0
fi
E=$(port); node embedded "$E"
throughput "$E" "embedded"
EMB=$(one_job "$E")
stop_all_nodes
A=$(port); W1=$(port); node api "$A"; node worker "$W1"
throughput "$A" "farm, 1 worker"
FARM=$(one_job "$A")
FIRST=$(first_image "$A")
BIG1=$(big "$A" 1); BIG41=$(big "$A" 4)
W2=$(port); node worker "$W2"
throughput "$A" "farm, 2 workers"
BIG42=$(big "$A" 4)
echo "one job POST to done (median of 5): embedded $EMB s, farm $FARM s, overhead $(echo "($FARM - $EMB) * 100 / $EMB" | bc -l | cut -c1-5) %"
echo "farm POST to first image, resident scene (median of 5): $FIRST s"
echo "large job $BIG (median of 3): whole on 1 worker $BIG1 s; split 4 on 1 worker $BIG41 s; split 4 on 2 workers $BIG42 s"
