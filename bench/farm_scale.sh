#!/usr/bin/env bash
# farm_scale.sh -- the farm's throughput with workers pinned to cores, and
# its own cost per job (docs/capacity.md reads these numbers):
#   for W in WORKERS (default "1 2"): a scratch redis-server (no ACL, so
#   INFO commandstats is readable; appendonly as committed), one api node,
#   W workers each pinned to core k (taskset -c k, --threads 1
#   --render-threads 1); a warm-up job per worker; then N small jobs
#   (default 20) submitted at once and drained.  Prints, per W: the wall
#   time and jobs/s; per job: Redis commands (INFO commandstats, minus the
#   idle rate measured for IDLE seconds first: heartbeats, blocking reads,
#   the reconciler), Redis network bytes in and out, Redis memory held per
#   finished job (used_memory, kept until --retention), Redis's time in
#   commands (commandstats usec) and its process CPU (INFO cpu), the api
#   node's and the workers' CPU (utime + stime from /proc); and the
#   commands that cost most.
# usage: bench/farm_scale.sh [BUILD_DIR]; N=20 WORKERS="1 2" IDLE=10 JOB_JSON=...
set -euo pipefail
cd "$(dirname "$0")/.."
B=${1:-build}
N=${N:-20}
IDLE=${IDLE:-10}
WORKERS=${WORKERS:-"1 2"}
JOB=${JOB_JSON:-'{"scene":"cornell","method":"mrcs","width":64,"height":64,"vpls":2000,"rows":50,"columns":100,"visibility":"raytrace"}'}
SCRATCH=$(mktemp -d)
PIDS=()
cleanup() { for p in "${PIDS[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null || true; rm -rf "$SCRATCH"; }
trap cleanup EXIT
now() { date +%s.%N; }
port() { echo $((20000 + RANDOM % 20000)); }
up() { for _ in $(seq 400); do curl -sf "http://127.0.0.1:$1/healthz" >/dev/null && return; sleep 0.05; done; echo "node on $1 did not start" >&2; exit 1; }
cpu_ticks() { awk '{print $14 + $15}' "/proc/$1/stat"; }
cmd_calls() { redis-cli -p "$RPORT" info commandstats | tr -d '\r' |
	sed -n 's/^cmdstat_\([a-z|]*\):calls=\([0-9]*\),usec=\([0-9]*\).*/\1 \2 \3/p' | sort; }
total_usec() { awk '{s += $3} END {print s + 0}' "$1"; }
redis_cpu() { redis-cli -p "$RPORT" info cpu | tr -d '\r' |
	awk -F: '/^used_cpu_(sys|user):/ {s += $2} END {printf "%.6f", s}'; }
total_calls() { awk '{s += $2} END {print s + 0}' "$1"; }
stat_of() { redis-cli -p "$RPORT" info "$1" | tr -d '\r' | sed -n "s/^$2:\([0-9]*\).*/\1/p"; }
TICK=$(getconf CLK_TCK)
counters() { # K: the Redis commands into $SCRATCH/cK, and as rcK inK outK memK aK wK the
	# Redis process CPU, its network bytes in and out, its memory, the api node's and the
	# workers' CPU ticks
	cmd_calls >"$SCRATCH/c$1"
	local w=0 p
	for p in "${WPIDS[@]}"; do w=$((w + $(cpu_ticks "$p"))); done
	declare -g "rc$1=$(redis_cpu)" "in$1=$(stat_of stats total_net_input_bytes)" \
		"out$1=$(stat_of stats total_net_output_bytes)" "mem$1=$(stat_of memory used_memory)" \
		"a$1=$(cpu_ticks "$APID")" "w$1=$w"
}
post() { curl -s -X POST "http://127.0.0.1:$API/v1/jobs" -d "${JOB%\}},\"seed\":$1}" |
	sed -n 's/.*"id":"\([^"]*\)".*/\1/p' | head -1; }
wait_all() { # ids...: until every one is done (one GET /v1/jobs a poll: the mirror, no Redis)
	# one jq a poll, not a grep per id: on 2 cores the 40 processes a poll
	# that greps took with 20 jobs held most of the core a second worker needs
	local want=$# ids
	ids=$(printf '%s\n' "$@" | jq -R . | jq -cs .)
	while :; do
		local counts
		counts=$(curl -s "http://127.0.0.1:$API/v1/jobs" | jq -r --argjson ids "$ids" \
			'[.jobs[] | select(.id as $i | $ids | index($i))] |
			 "\(map(select(.state == "done")) | length) \(map(select(.state == "failed" or .state == "cancelled")) | length)"')
		[ "${counts#* }" = 0 ] || { echo "a job failed or was cancelled" >&2; exit 1; }
		[ "${counts% *}" = "$want" ] && return
		sleep 0.5
	done
}

echo "farm_scale: $N jobs of $JOB; $(nproc) cores; load $(cut -d' ' -f1-3 /proc/loadavg)"
for W in $WORKERS; do
	RPORT=$(port)
	redis-server --port "$RPORT" --bind 127.0.0.1 --save '' --appendonly yes --appendfsync everysec \
		--dir "$SCRATCH" >"$SCRATCH/redis-$W.log" 2>&1 &
	PIDS+=($!)
	for _ in $(seq 100); do redis-cli -p "$RPORT" ping >/dev/null 2>&1 && break; sleep 0.05; done
	REDIS=redis://127.0.0.1:$RPORT
	API=$(port)
	"$B/lumatrixd" --listen 127.0.0.1:$API --redis "$REDIS" --role api 2>>"$SCRATCH/nodes.log" &
	APID=$!
	PIDS+=($APID)
	up "$API"
	WPIDS=()
	for ((k = 0; k < W; k++)); do
		WP=$(port)
		taskset -c $((k % $(nproc))) "$B/lumatrixd" --listen 127.0.0.1:$WP --redis "$REDIS" --role worker \
			--threads 1 --render-threads 1 2>>"$SCRATCH/nodes.log" &
		WPIDS+=($!)
		PIDS+=($!)
		up "$WP"
	done
	# warm-up: a job per worker (scene loads, VPL caches)
	warm=()
	for ((k = 0; k < W; k++)); do warm+=($(post $((1000 + k)))); done
	wait_all "${warm[@]}"
	# the idle rate: what the farm asks of Redis with nothing to do
	cmd_calls >"$SCRATCH/i0"
	ri0=$(redis_cpu)
	sleep "$IDLE"
	cmd_calls >"$SCRATCH/i1"
	ri1=$(redis_cpu)
	idle_rate=$(echo "($(total_calls "$SCRATCH/i1") - $(total_calls "$SCRATCH/i0")) / $IDLE" | bc -l)
	idle_usec=$(echo "($(total_usec "$SCRATCH/i1") - $(total_usec "$SCRATCH/i0")) / $IDLE" | bc -l)
	idle_cpu=$(echo "($ri1 - $ri0) / $IDLE" | bc -l)
	counters 0
	t0=$(now)
	ids=()
	for i in $(seq "$N"); do ids+=($(post "$i")); done
	wait_all "${ids[@]}"
	t1=$(now)
	counters 1
	wall=$(echo "$t1 - $t0" | bc -l)
	calls=$(($(total_calls "$SCRATCH/c1") - $(total_calls "$SCRATCH/c0")))
	per_job=$(echo "($calls - $idle_rate * $wall) / $N" | bc -l)
	printf 'W=%d: %d jobs in %.2f s = %.3f jobs/s\n' "$W" "$N" "$wall" "$(echo "$N / $wall" | bc -l)"
	printf '  Redis: %.1f commands/job (%d in the run, minus %.1f/s idle x %.1f s); idle rate %.1f commands/s\n' \
		"$per_job" "$calls" "$idle_rate" "$wall" "$idle_rate"
	usec=$(($(total_usec "$SCRATCH/c1") - $(total_usec "$SCRATCH/c0")))
	printf '  Redis time in commands: %.0f us/job (commandstats, less %.0f us/s idle); Redis process CPU %.2f ms/job (less %.2f ms/s idle)\n' \
		"$(echo "($usec - $idle_usec * $wall) / $N" | bc -l)" "$idle_usec" \
		"$(echo "(($rc1 - $rc0) - $idle_cpu * $wall) * 1000 / $N" | bc -l)" "$(echo "$idle_cpu * 1000" | bc -l)"
	printf '  Redis net: %.0f bytes in, %.0f bytes out per job; memory held %.0f bytes per finished job\n' \
		"$(echo "($in1 - $in0) / $N" | bc -l)" "$(echo "($out1 - $out0) / $N" | bc -l)" \
		"$(echo "($mem1 - $mem0) / $N" | bc -l)"
	printf '  CPU per job: api node %.1f ms, workers %.1f ms\n' \
		"$(echo "($a1 - $a0) * 1000 / $TICK / $N" | bc -l)" "$(echo "($w1 - $w0) * 1000 / $TICK / $N" | bc -l)"
	echo "  commands in the run (calls): $(join -a1 -e0 -o 0,1.2,2.2 "$SCRATCH/c1" "$SCRATCH/c0" |
		awk '{d = $2 - $3; if (d > 0) print d, $1}' | sort -rn | head -12 | awk '{printf "%s %s, ", $2, $1}')"
	for p in "${PIDS[@]}"; do kill "$p" 2>/dev/null || true; done
	wait 2>/dev/null || true
	PIDS=()
done
