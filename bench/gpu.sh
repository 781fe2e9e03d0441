#!/usr/bin/env bash
# gpu.sh -- the one run to make when a machine with a GPU is at hand: at
# most 10 minutes, one report file.
#
#   bash bench/gpu.sh [--build DIR] [--out FILE] [--quick|--tiny]
#
# It builds nothing: run `make build` first.  Steps, each under its own
# time limit (the limits add up to 530 s, so the whole run ends within
# 10 minutes whatever the machine; a step that runs out says so in the
# report and the run goes on):
#   1. the machine: CPU, nvidia-smi, the EGL devices and which context a
#      render gets (build/bench/bench_gl: the hardware one where there is
#      one, else llvmpipe);
#   2. the shadow-map oracle against rays: the same reference render of
#      cornell and of temple with each, their relative RMS difference;
#   3. temple at the run's size with MRCS 300 rows + 900 columns, shadow
#      maps (on the GPU where there is one) and rays (CPU), wall and CPU s;
#   4. the same with --target-error 0.02 (MRCS, the automatic budget);
#   5. a brute-force reference of temple (fewer VPLs: its time per column
#      is what is measured), shadow maps and rays;
#   6. the daemon's first image: POST to the first progressive PNG of a
#      temple job on a resident scene, shadow maps and rays.
# Sizes: default 640x480 with 100k VPLs (the results table's); --quick
# 160x120 with 10k VPLs; --tiny 48x36 with 1000 VPLs (the test suite's
# check of this script on llvmpipe, on cornell instead of temple).  Report: FILE (default
# build/bench-out/gpu-report.txt), every line also on stdout.
set -uo pipefail
cd "$(dirname "$0")/.."
B=build OUT= W=640 H=480 VPLS=100000 REF_VPLS=10000 AGREE_VPLS=2000 SIZE=full SC=temple
AGREE="cornell temple"
while [ $# -gt 0 ]; do
  case "$1" in
    --build) B=$2; shift ;;
    --out) OUT=$2; shift ;;
    --quick) W=160 H=120 VPLS=10000 REF_VPLS=2000 AGREE_VPLS=1000 SIZE=quick ;;
    --tiny) W=48 H=36 VPLS=1000 REF_VPLS=300 AGREE_VPLS=300 SIZE=tiny SC=cornell AGREE=cornell ;;
    -h|--help) sed -n '2,30p' "$0"; exit 0 ;;
    *) echo "gpu.sh: unknown argument '$1' (try --help)" >&2; exit 2 ;;
  esac
  shift
done
for f in lumatrix lumatrixd bench/bench_gl; do
  [ -x "$B/$f" ] || { echo "gpu.sh: $B/$f is missing: run 'make build' first" >&2; exit 2; }
done
OUT=${OUT:-$B/bench-out/gpu-report.txt}
mkdir -p "$(dirname "$OUT")"
: >"$OUT"
TMP=$(mktemp -d)
DPID=
cleanup() { [ -n "$DPID" ] && kill "$DPID" 2>/dev/null; rm -rf "$TMP"; }
trap cleanup EXIT
say() { echo "$*" | tee -a "$OUT"; }
START=$(date +%s)

# run LIMIT LABEL CMD...: runs CMD under a time limit; says its wall and
# CPU seconds, or that it ran out or failed (with its last error line).
run() {
  local limit=$1 label=$2 rc wall user sys; shift 2
  timeout "$limit" /usr/bin/time -f '%e %U %S' -o "$TMP/time" "$@" >"$TMP/out" 2>"$TMP/err"
  rc=$?
  if [ $rc -eq 0 ]; then
    read -r wall user sys <"$TMP/time"
    say "$label: $wall s wall, $(printf '%.2f' "$(echo "$user + $sys" | bc)") CPU s"
  elif [ $rc -eq 124 ]; then
    say "$label: ran out of its $limit s"
  else
    say "$label: failed (exit $rc): $(grep -v '^Command exited' "$TMP/err" | tail -1)"
  fi
  return $rc
}

say "# bench/gpu.sh report ($SIZE: ${W}x${H}, $VPLS VPLs), $(date -u +%Y-%m-%dT%H:%M:%SZ)"
say "commit $(git rev-parse --short HEAD 2>/dev/null || echo unknown)"
say ""
say "## 1. machine"
say "cpu: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')"
if command -v nvidia-smi >/dev/null 2>&1; then
  nvidia-smi -L 2>&1 | sed 's/^/nvidia-smi: /' | tee -a "$OUT"
else
  say "nvidia-smi: not installed"
fi
timeout 20 "$B/bench/bench_gl" 2>&1 | tee -a "$OUT"
if grep -q '^gl: platform egl-device' "$OUT"; then
  say "=> a hardware EGL device: shadow maps run on the GPU"
else
  say "=> no hardware EGL device: shadow maps run on a software GL renderer (the timings below are not a GPU's)"
fi

say ""
say "## 2. shadow maps against rays (reference renders, $AGREE_VPLS VPLs)"
for sc in $AGREE; do
  for vis in shadowmap raytrace; do
    run 25 "$sc reference ${W}x${H} $vis" "$B/lumatrix" render "$sc" --method reference \
      --width "$W" --height "$H" --vpls "$AGREE_VPLS" --visibility "$vis" --quiet -o "$TMP/$sc-$vis.exr"
  done
  if [ -s "$TMP/$sc-shadowmap.exr" ] && [ -s "$TMP/$sc-raytrace.exr" ]; then
    d=$("$B/lumatrix" compare "$TMP/$sc-shadowmap.exr" "$TMP/$sc-raytrace.exr")
    say "$sc: shadow maps differ from rays by $(printf '%.3f' "$(echo "100 * $d" | bc -l)") % relative RMS"
  fi
done

say ""
say "## 3. $SC ${W}x${H}, $VPLS VPLs, MRCS 300 rows + 900 columns"
for vis in shadowmap raytrace; do
  run 55 "$SC mrcs 300+900 $vis" "$B/lumatrix" render $SC --method mrcs --rows 300 \
    --columns 900 --width "$W" --height "$H" --vpls "$VPLS" --visibility "$vis" --quiet \
    -o "$TMP/mrcs-$vis.exr"
done

say ""
say "## 4. $SC ${W}x${H}, $VPLS VPLs, --target-error 0.02"
for vis in shadowmap raytrace; do
  run 55 "$SC target 2 % $vis" "$B/lumatrix" render $SC --method mrcs --target-error 0.02 \
    --width "$W" --height "$H" --vpls "$VPLS" --visibility "$vis" --quiet -o "$TMP/te-$vis.exr"
done

say ""
say "## 5. brute force: $SC ${W}x${H}, $REF_VPLS VPLs (every column)"
for vis in shadowmap raytrace; do
  if run 40 "$SC reference $vis" "$B/lumatrix" render $SC --method reference \
       --width "$W" --height "$H" --vpls "$REF_VPLS" --visibility "$vis" --quiet -o "$TMP/ref-$vis.exr"; then
    read -r wall _ <"$TMP/time"
    say "  $(printf '%.3f' "$(echo "1000 * $wall / $REF_VPLS" | bc -l)") ms wall a column"
  fi
done

say ""
say "## 6. the daemon's first image ($SC ${W}x${H}, $VPLS VPLs, MRCS, resident scene)"
PORT=$((20000 + RANDOM % 20000))
URL=http://127.0.0.1:$PORT
"$B/lumatrixd" --listen 127.0.0.1:$PORT 2>"$TMP/daemon.log" &
DPID=$!
for _ in $(seq 200); do curl -sf "$URL/healthz" >/dev/null && break; sleep 0.1; done
if ! curl -sf "$URL/healthz" >/dev/null; then
  say "daemon: did not answer /healthz: $(tail -1 "$TMP/daemon.log")"
else
  say "healthz: $(curl -s "$URL/healthz" | head -c 400)"
  jid() { sed -n 's/.*"id":"\([^"]*\)".*/\1/p' | head -1; }
  # make $SC resident (scene, BVH, VPLs of this count) before timing
  J=$(curl -s -X POST "$URL/v1/jobs" -d "{\"scene\":\"$SC\",\"method\":\"mrcs\",\"width\":32,\"height\":24,\"vpls\":$VPLS,\"rows\":20,\"columns\":20,\"visibility\":\"raytrace\"}" | jid)
  curl -s -o /dev/null --max-time 40 "$URL/v1/jobs/$J/image.png?after=0&timeout=40"
  for vis in shadowmap raytrace; do
    t0=$(date +%s.%N)
    J=$(curl -s -X POST "$URL/v1/jobs" -d "{\"scene\":\"$SC\",\"method\":\"mrcs\",\"width\":$W,\"height\":$H,\"vpls\":$VPLS,\"visibility\":\"$vis\"}" | jid)
    code=$(curl -s -o /dev/null -w '%{http_code}' --max-time 25 "$URL/v1/jobs/$J/image.png?after=0&timeout=25")
    t1=$(date +%s.%N)
    if [ "$code" = 200 ]; then
      say "daemon $vis: first image $(printf '%.2f' "$(echo "$t1 - $t0" | bc)") s after the POST"
    else
      say "daemon $vis: no image within 25 s (HTTP $code): $(curl -s "$URL/v1/jobs/$J" | head -c 300)"
    fi
    curl -s -X DELETE "$URL/v1/jobs/$J" >/dev/null
  done
fi
kill "$DPID" 2>/dev/null; wait "$DPID" 2>/dev/null; DPID=

say ""
say "total $(( $(date +%s) - START )) s; report: $OUT"
