#!/bin/bash
# bench/methods.sh -- an equal-time table of every method against the
# reference on the bench scenes: time, shadow maps, rows, error.
#
#   bash bench/methods.sh [BUILD]      (BUILD: the build folder, default build)
#   env: SCENES ("cornell glossy" where built), SIZE (96), VPLS (4000),
#        VIS (shadowmap|raytrace), CUBE (256)
#
# Equal time: mrcs at 100 rows x 300 columns sets the budget T (its total
# render time); importance, mrcs and lightslice then run passes under
# --time-limit T; visclust and clustvis are one-pass methods, so each runs
# at three budgets and the table keeps the one whose time is nearest T.
# The reference uses the same VPLs and visibility, so the error is the
# method's sampling error alone (DESIGN.md section 2).
# "maps" counts every shadow map, the rows' cube maps included (raytrace:
# the distinct visibility sources).
set -u
BUILD=${1:-build}
B=$BUILD/lumatrix
SIZE=${SIZE:-96}
VPLS=${VPLS:-4000}
VIS=${VIS:-shadowmap}
CUBE=${CUBE:-256}
if [ -z "${SCENES:-}" ]; then
	SCENES=cornell
	[ -f "$BUILD/scenes/glossy.glb" ] && SCENES="$SCENES $BUILD/scenes/glossy.glb"
fi
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
COMMON="--vpls $VPLS --width $SIZE --height $SIZE --visibility $VIS --cube-size $CUBE --quiet"

run() { # name scene args... -> "time maps rows error"
	local name=$1 scene=$2
	shift 2
	"$B" render "$scene" $COMMON "$@" -o "$T/$name.exr" --stats "$T/$name.json" || return 1
	local err=0
	[ -f "$T/ref.exr" ] && [ "$name" != ref ] && err=$("$B" compare "$T/$name.exr" "$T/ref.exr")
	python3 - "$T/$name.json" "$err" <<'PY'
import json, sys
d = json.load(open(sys.argv[1])); c = d["counts"]
maps = c["shadow_maps"] if d["visibility"] == "shadowmap" else c["clusters"]
print("%.2f %d %d %s" % (d["seconds"]["render_total"], maps, c["rows"], sys.argv[2]))
PY
}

row() { printf "%-11s %-52s %8s %8s %6s %9s\n" "$@"; }

for S in $SCENES; do
	rm -f "$T/ref.exr"
	echo "scene $(basename "$S" .glb): ${SIZE}x${SIZE}, $VPLS VPLs, $VIS visibility, cube $CUBE, $(nproc) cores"
	row method parameters "time_s" "maps" rows "rel_rms"
	read -r t m r e <<<"$(run ref "$S" --method reference)"
	row reference "-" "$t" "$m" "$r" 0
	read -r TB m r e <<<"$(run mrcs0 "$S" --method mrcs --rows 100 --columns 300)"
	row "mrcs" "rows 100 columns 300 (sets T)" "$TB" "$m" "$r" "$e"
	for spec in "importance|--method importance --columns 300 --time-limit $TB" \
		    "mrcs|--method mrcs --rows 100 --columns 300 --time-limit $TB" \
		    "lightslice|--method lightslice --slices 100 --columns 100 --neighbours 8 --time-limit $TB"; do
		name=${spec%%|*}
		args=${spec#*|}
		read -r t m r e <<<"$(run "$name" "$S" $args)"
		row "$name" "$(echo "$args" | sed 's/--method [a-z]* //; s/--//g')" "$t" "$m" "$r" "$e"
	done
	for spec in "visclust|shadowmaps|100 200 400|--rows 100" "clustvis|clusters|25 50 100|"; do
		IFS='|' read -r name key budgets extra <<<"$spec"
		best=""
		for k in $budgets; do
			read -r t m r e <<<"$(run "$name$k" "$S" --method "$name" $extra --$key "$k")"
			d=$(python3 -c "print(abs($t - $TB))")
			if [ -z "$best" ] || python3 -c "import sys; sys.exit(0 if $d < $bestd else 1)"; then
				best="$t $m $r $e"
				bestd=$d
				bestk=$k
			fi
		done
		read -r t m r e <<<"$best"
		row "$name" "$(echo "$extra" | sed 's/--//g') $key $bestk" "$t" "$m" "$r" "$e"
	done
	echo
done
