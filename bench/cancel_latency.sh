#!/usr/bin/env bash
# cancel_latency.sh -- how long a cancel takes in each long stage (issue 31,
# 6): one lumatrixd, a job that spends seconds in STAGE, a DELETE once the
# job's document first shows that stage (polled every 20 ms), and the time
# until its document reads cancelled: wall seconds, and the daemon's CPU
# seconds over that interval (utime+stime from /proc, every thread), the
# median of RUNS runs (each its own seed, so no VPL set is cached); then
# until no VPL trace or scene load runs any more.
# usage: bench/cancel_latency.sh [BUILD_DIR] [STAGE...]   (RUNS=3)
#   stages: vpls (2,000,000 VPLs), gbuffer (4096x4096 spp 4), oracle_setup
#   (4096x4096 spp 1), load (a 2,000,000-triangle grid, written here in
#   temple's place through --scene-dir, on a daemon started afresh for
#   each run so that it is not resident yet: the job is cancelled while
#   the scene is parsed and its BVH built, 3.5 s in all on the idle VM)
set -euo pipefail
cd "$(dirname "$0")/.."
B=${1:-build}
shift || true
STAGES=${*:-vpls gbuffer}
RUNS=${RUNS:-3}
S=$(mktemp -d)
DPID=
trap 'kill $DPID 2>/dev/null; wait 2>/dev/null; rm -rf "$S"' EXIT
# the load stage's scene: the library with temple.glb a 2M-triangle grid
mkdir "$S/lib"
for f in "$B"/scenes/*.glb; do ln -s "$(realpath "$f")" "$S/lib/"; done
case " $STAGES " in *" load "*)
	rm "$S/lib/temple.glb"
	python3 - "$S/lib/temple.glb" 1000 <<'PY'
import array, json, struct, sys
path, n = sys.argv[1], int(sys.argv[2])  # n x n quads: 2 n^2 triangles in y = 0
pos, idx, w = array.array("f"), array.array("I"), n + 1
for j in range(w):
    pos.extend([c for i in range(w) for c in (i / n, 0.0, j / n)])
for j in range(n):
    idx.extend([k for a in range(j * w, j * w + n) for k in (a, a + w, a + 1, a + 1, a + w, a + w + 1)])
nv, ni = len(pos) // 3, len(idx)
doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
       "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
       "accessors": [{"bufferView": 0, "componentType": 5126, "count": nv, "type": "VEC3",
                      "min": [0, 0, 0], "max": [1, 0, 1]},
                     {"bufferView": 1, "componentType": 5125, "count": ni, "type": "SCALAR"}],
       "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": nv * 12},
                       {"buffer": 0, "byteOffset": nv * 12, "byteLength": ni * 4}],
       "buffers": [{"byteLength": nv * 12 + ni * 4}]}
js = json.dumps(doc).encode()
js += b" " * (-len(js) % 4)
binary = pos.tobytes() + idx.tobytes()
with open(path, "wb") as f:
    f.write(struct.pack("<4sII", b"glTF", 2, 28 + len(js) + len(binary)))
    f.write(struct.pack("<I4s", len(js), b"JSON") + js + struct.pack("<I4s", len(binary), b"BIN\0"))
    f.write(binary)
PY
	;;
esac
start_daemon() {
	if [ -n "$DPID" ]; then kill "$DPID" 2>/dev/null; wait "$DPID" 2>/dev/null || true; fi
	PORT=$((20000 + RANDOM % 20000))
	"$B/lumatrixd" --listen "127.0.0.1:$PORT" --memory-budget 12G --job-threads 1 \
		--scene-dir "$S/lib" 2>>"$S/daemon.log" & DPID=$!
	for _ in $(seq 400); do curl -sf "http://127.0.0.1:$PORT/healthz" >/dev/null && break; sleep 0.05; done
}
start_daemon
TCK=$(getconf CLK_TCK)
job() { # stage seed
	case $1 in
	vpls) echo "{\"scene\":\"cornell\",\"method\":\"importance\",\"width\":32,\"height\":32,\"vpls\":2000000,\"columns\":40,\"visibility\":\"raytrace\",\"seed\":$2}";;
	gbuffer) echo "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":4096,\"height\":4096,\"spp\":4,\"vpls\":1000,\"rows\":20,\"columns\":40,\"visibility\":\"raytrace\",\"seed\":$2}";;
	oracle_setup) echo "{\"scene\":\"cornell\",\"method\":\"mrcs\",\"width\":4096,\"height\":4096,\"spp\":1,\"vpls\":1000,\"rows\":20,\"columns\":40,\"visibility\":\"raytrace\",\"seed\":$2}";;
	load) echo "{\"scene\":\"temple\",\"method\":\"mrcs\",\"width\":32,\"height\":32,\"vpls\":1000,\"rows\":20,\"columns\":40,\"visibility\":\"raytrace\",\"seed\":$2}";;
	esac
}
median() { sort -g | awk '{a[NR] = $1} END {print a[int((NR + 1) / 2)]}'; }
for st in $STAGES; do
	: >"$S/wall"; : >"$S/cpu"; : >"$S/wall_stop"; : >"$S/cpu_stop"
	for r in $(seq "$RUNS"); do
		[ "$st" = load ] && start_daemon # the grid not resident yet
		id=$(curl -s -X POST "http://127.0.0.1:$PORT/v1/jobs" -d "$(job "$st" $((1000 + r)))" |
			jq -r .id)
		[ -n "$id" ] && [ "$id" != null ] || { echo "$st: POST refused" >&2; exit 1; }
		seen=0
		for _ in $(seq 20000); do # until the job is in the stage
			d=$(curl -s "http://127.0.0.1:$PORT/v1/jobs/$id")
			s=$(jq -r .stage <<<"$d")
			if [ "$s" = "$st" ]; then
				seen=1; break
			fi
			case $(jq -r .state <<<"$d") in done|failed|cancelled) break;; esac
			sleep 0.02
		done
		[ "$seen" = 1 ] || { echo "$st run $r: never seen in the stage ($s)" >&2; continue; }
		# one client process for the DELETE and the polls after it (every
		# 10 ms): a curl and a jq a poll cost tenths of a second on a loaded VM
		read -r w c ws cs < <(python3 - "$PORT" "$id" "$DPID" "$TCK" <<'PY'
import json, sys, time, urllib.request
port, jid, pid, tck = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
def cpu():
    f = open("/proc/%s/stat" % pid).read().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / tck
url = "http://127.0.0.1:%s/v1/jobs/%s" % (port, jid)
c0, t0 = cpu(), time.monotonic()
urllib.request.urlopen(urllib.request.Request(url, method="DELETE")).read()
while json.load(urllib.request.urlopen(url))["state"] != "cancelled":
    time.sleep(0.01)
t1, c1 = time.monotonic(), cpu()
# and until no VPL trace runs (one nobody waits for stops at its next
# batch) and no scene loads (one nobody waits for finishes and is kept)
while sum(e.get("vpl_traces", 0) + e.get("loading", False) for e in json.load(
        urllib.request.urlopen("http://127.0.0.1:%s/v1/scenes" % port))["scenes"]):
    time.sleep(0.01)
print("%.3f %.2f %.3f %.2f" % (t1 - t0, c1 - c0, time.monotonic() - t0, cpu() - c0))
PY
		)
		p=$(curl -s "http://127.0.0.1:$PORT/v1/jobs/$id" | jq -r .progress)
		echo "$st run $r: cancelled $w s wall, $c CPU s after the DELETE (progress $p);" \
			"no trace or load running after $ws s, $cs CPU s"
		echo "$w" >>"$S/wall"; echo "$c" >>"$S/cpu"; echo "$ws" >>"$S/wall_stop"; echo "$cs" >>"$S/cpu_stop"
		sleep 1
	done
	echo "$st: median of $(wc -l <"$S/wall") runs: cancelled after $(median <"$S/wall") s wall," \
		"$(median <"$S/cpu") CPU s; no trace or load running after $(median <"$S/wall_stop") s," \
		"$(median <"$S/cpu_stop") CPU s"
done
