#!/bin/bash
# bench/spp.sh -- what antialiasing costs: the render time of each scene
# and size at each spp, the median of RUNS renders, and its ratio to the
# 1-spp median; with the edge pixels' share and the gather points.
#
#   bash bench/spp.sh [BUILD]          (BUILD: the build folder, default build)
#   env: SCENES ("cornell temple trees": names or .glb paths), SIZES ("320x240 640x480"),
#        SPPS ("1 2 4 8"), RUNS (3), METHOD (mrcs), VIS (raytrace),
#        ARGS (further render options)
#
# Columns: scene, size, spp, edge pixels (% of pixels), gather points, the
# median render time (lm_render's total, s) and its stages (rows,
# clustering, columns), the ratio of the median to spp 1's.  The scene is
# loaded and its BVH built once per render, outside the timed total.
set -u
BUILD=${1:-build}
B=$BUILD/lumatrix
SCENES=${SCENES:-cornell temple trees}
SIZES=${SIZES:-320x240 640x480}
SPPS=${SPPS:-1 2 4 8}
RUNS=${RUNS:-3}
METHOD=${METHOD:-mrcs}
VIS=${VIS:-raytrace}
ARGS=${ARGS:-}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT

printf '%-8s %-8s %4s %8s %8s %8s %7s %7s %7s %6s\n' scene size spp edge% points total rows clust cols ratio
for scene in $SCENES; do
	for size in $SIZES; do
		w=${size%x*}
		h=${size#*x}
		base=
		for spp in $SPPS; do
			for r in $(seq "$RUNS"); do
				"$B" render "$scene" --method "$METHOD" --visibility "$VIS" --width "$w" \
					--height "$h" --spp "$spp" --quiet $ARGS -o "$T/o.exr" \
					--stats "$T/$r.json" || exit 1
			done
			# The run with the median total, and its stages.
			line=$(for r in $(seq "$RUNS"); do
				jq -r '[.seconds.render_total, .seconds.rows, .seconds.clustering,
					.seconds.columns, .counts.edge_pixels, .counts.gather_points]
					| @tsv' "$T/$r.json"
			done | sort -g | sed -n "$(((RUNS + 1) / 2))p")
			read -r tot rows clu cols edge pts <<<"$line"
			[ -z "$base" ] && base=$tot
			awk -v s="$(basename "$scene" .glb)" -v z="$size" -v p="$spp" -v e="$edge" -v n="$((w * h))" \
				-v g="$pts" -v t="$tot" -v a="$rows" -v c="$clu" -v k="$cols" -v b="$base" \
				'BEGIN { printf "%-8s %-8s %4d %7.1f%% %8d %8.2f %7.2f %7.2f %7.2f %5.2fx\n",
					s, z, p, 100 * e / n, g, t, a, c, k, t / b }'
		done
	done
done
