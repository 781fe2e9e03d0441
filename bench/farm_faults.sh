#!/usr/bin/env bash
# farm_faults.sh -- issue 31's fault run, as an operator would do it: one
# api node and two workers against redis-server with the committed
# deploy/redis/lumatrix.conf (port, dir and password replaced, plus a
# user for this script's own DBSIZE/INFO), 20 small jobs, and while they
# run (seconds after the submissions):
#   1 SIGKILL worker 0 (restarted at 3, as a supervisor would)
#   4 SIGSTOP worker 1 (SIGCONT at 14: it ends its job late)
#   6 SIGKILL Redis (restarted at 7 from its AOF)
#   9 SIGKILL the api node (restarted at 10)
# Reports: jobs done, each stored exactly once (renders = 1), each EXR
# byte for byte the CLI's, the Redis key count and used memory before the
# jobs, after them and after the retention.
# usage: bench/farm_faults.sh [BUILD_DIR]  (RETENTION=20 CLAIM=2)
set -euo pipefail
cd "$(dirname "$0")/.."
B=${1:-build}
RETENTION=${RETENTION:-90}
CLAIM=${CLAIM:-2}
S=$(mktemp -d)
declare -A PID
cleanup() { for p in "${PID[@]}"; do kill -CONT "$p" 2>/dev/null; kill "$p" 2>/dev/null || true; done; wait 2>/dev/null; rm -rf "$S"; }
trap cleanup EXIT
port() { echo $((20000 + RANDOM % 20000)); }
PW=faults-$(od -An -tx8 -N8 /dev/urandom | tr -d ' ')
RPORT=$(port); APORT=$(port); W0=$(port); W1=$(port)
sed -e "s|^port .*|port $RPORT|" -e "s|^dir .*|dir $S|" -e "s|CHANGE-ME-redis-password|$PW|" \
	deploy/redis/lumatrix.conf > "$S/redis.conf"
echo "user lmbench on >$PW ~* &* +@all" >> "$S/redis.conf"
echo "$PW" > "$S/pw"
admin() { redis-cli -p "$RPORT" --user lmbench --pass "$PW" --no-auth-warning "$@"; }
redis_start() {
	redis-server "$S/redis.conf" >>"$S/redis.log" 2>&1 & PID[redis]=$!
	for _ in $(seq 200); do [ "$(admin ping 2>/dev/null)" = PONG ] && return; sleep 0.05; done
	echo "redis did not start" >&2; exit 1
}
up() { for _ in $(seq 400); do curl -sf "http://127.0.0.1:$1/healthz" >/dev/null && return; sleep 0.05; done; echo "node on $1 did not start" >&2; exit 1; }
node() { # name role port
	"$B/lumatrixd" --listen "127.0.0.1:$3" --redis "redis://lumatrix:@127.0.0.1:$RPORT" \
		--redis-password-file "$S/pw" --role "$2" --claim-after "$CLAIM" --retention "$RETENTION" \
		--render-threads 1 --threads 1 2>>"$S/$1.log" & PID[$1]=$!
	up "$3"
}
mem() { # used_memory, of it the dataset, and the clients' buffers
	admin info memory | tr -d '\r' | awk -F: '$1 == "used_memory" {u = $2} $1 == "used_memory_dataset" {d = $2}
		$1 == "mem_clients_normal" {c = $2} END {printf "%s (dataset %s, clients %s)", u, d, c}'
}
ARGS="--method mrcs --width 64 --height 64 --vpls 2000 --rows 50 --columns 100 --passes 4 --visibility raytrace"
JOB='{"scene":"cornell","method":"mrcs","width":64,"height":64,"vpls":2000,"rows":50,"columns":100,"passes":4,"visibility":"raytrace"'
redis_start
node api api "$APORT"; node w0 worker "$W0"; node w1 worker "$W1"
KEYS0=$(admin dbsize); MEM0=$(mem)
IDS=()
for i in $(seq 20); do
	id=$(curl -s -X POST "http://127.0.0.1:$APORT/v1/jobs" -d "$JOB,\"seed\":$i}" | sed -n 's/.*"id":"\([^"]*\)".*/\1/p')
	[ -n "$id" ] || { echo "POST $i refused" >&2; exit 1; }
	IDS+=("$id")
done
t0=$(date +%s.%N)
at() { while [ "$(echo "$(date +%s.%N) - $t0 < $1" | bc)" = 1 ]; do sleep 0.05; done; echo "t=$1: $2"; }
at 1 "SIGKILL worker 0"; kill -KILL "${PID[w0]}"
at 3 "worker 0 restarted"; node w0 worker "$W0"
at 4 "SIGSTOP worker 1"; kill -STOP "${PID[w1]}"
at 6 "SIGKILL redis"; kill -KILL "${PID[redis]}"; wait "${PID[redis]}" 2>/dev/null || true
at 7 "redis restarted from its AOF"; redis_start
at 9 "SIGKILL the api node"; kill -KILL "${PID[api]}"; wait "${PID[api]}" 2>/dev/null || true
at 10 "api node restarted"; node api api "$APORT"
at 14 "SIGCONT worker 1"; kill -CONT "${PID[w1]}"
done_n=0; once=0; same=0; bad=()
for i in $(seq 20); do # every job's end first (within the retention), then the CLI's images
	id=${IDS[$((i - 1))]}
	for _ in $(seq 1200); do
		st=$(curl -s "http://127.0.0.1:$APORT/v1/jobs/$id" | sed -n 's/.*"state":"\([a-z]*\)".*/\1/p')
		case $st in done|failed|cancelled) break;; esac; sleep 0.25
	done
	[ "$st" = done ] && done_n=$((done_n + 1)) || bad+=("$id:$st")
	[ "$(admin hget "lm:job:$id" renders)" = 1 ] && once=$((once + 1))
	curl -s -o "$S/farm-$i.exr" "http://127.0.0.1:$APORT/v1/jobs/$id/image.exr"
done
t1=$(date +%s.%N)
KEYS1=$(admin dbsize); MEM1=$(mem)
per=$(admin hgetall lm:worker-jobs | paste - - | awk '{s += $2} END {print s + 0}')
for i in $(seq 20); do
	"$B/lumatrix" render cornell $ARGS --seed "$i" --quiet -o "$S/cli-$i.exr"
	cmp -s "$S/farm-$i.exr" "$S/cli-$i.exr" && same=$((same + 1)) || bad+=("${IDS[$((i - 1))]}:exr")
done
left=$(echo "$RETENTION + $RETENTION / 2 + 2 - ($(date +%s.%N) - $t1)" | bc | cut -d. -f1)
[ "${left:-0}" -gt 0 ] && sleep "$left"
KEYS2=$(admin dbsize); MEM2=$(mem)
echo "jobs done: $done_n/20, stored exactly once (renders=1): $once/20, EXR = CLI's: $same/20"
echo "jobs counted in lm:worker-jobs: $per; all ended $(echo "$t1 - $t0" | bc | cut -c1-5) s after the submissions"
echo "redis keys: $KEYS0 before, $KEYS1 after the jobs, $KEYS2 after the retention ($RETENTION s)"
echo "used_memory: $MEM0 before, $MEM1 after the jobs, $MEM2 after the retention"
echo "kept after the retention: $(admin --scan | sort | while read -r k; do printf '%s %s B (%s); ' "$k" "$(admin memory usage "$k")" "$(admin type "$k")"; done)Lua scripts $(admin info memory | tr -d '\r' | awk -F: '$1 == "used_memory_scripts" {print $2}') B"
echo "redis log: $(grep -c -E 'CRITICAL|NOPERM' "$S/redis.log" || true) CRITICAL/NOPERM lines; worker take-overs: $(cat "$S"/w*.log | grep -c 'farm entry taken over' || true)"
[ ${#bad[@]} -eq 0 ] || { echo "not right: ${bad[*]}"; exit 1; }
