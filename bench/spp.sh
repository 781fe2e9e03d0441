#!/bin/bash
# bench/spp.sh -- what antialiasing costs: each scene and size at each
# spp, the median of RUNS renders, and its ratio to spp 1's median; with
# the edge pixels' share and the gather points.
#
#   bash bench/spp.sh [BUILD]          (BUILD: the build folder, default build)
#   env: SCENES ("cornell temple trees": names or .glb paths),
#        SIZES ("320x240 640x480"), SPPS ("1 2 4 8"), RUNS (3),
#        METHOD (mrcs), VIS (raytrace), ARGS (further render options)
#
# The spp values of a scene and size take turns (run 1 of every spp, then
# run 2, ...), so that a machine whose load changes over minutes loads all
# of them alike.  Columns: scene, size, spp, edge pixels (% of pixels),
# gather points; the median render wall time (lm_render's total, s) and
# the rows, clustering and columns stages of that run; the median CPU time
# of the whole process (user + system, s: scene loading and the BVH
# included, so its ratio understates the render's); the ratios of both
# medians to spp 1's.  CPU time is what to compare on a shared machine:
# other processes stretch wall time far more than CPU time.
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

printf '%-8s %-8s %4s %7s %8s %7s %6s %6s %6s %7s %6s %6s\n' scene size spp edge% points \
	wall rows clust cols cpu wall/1 cpu/1
for scene in $SCENES; do
	name=$(basename "$scene" .glb)
	for size in $SIZES; do
		w=${size%x*}
		h=${size#*x}
		for r in $(seq "$RUNS"); do
			for spp in $SPPS; do
				/usr/bin/time -f "%U %S" -o "$T/$spp-$r.cpu" "$B" render "$scene" \
					--method "$METHOD" --visibility "$VIS" --width "$w" --height "$h" \
					--spp "$spp" --quiet $ARGS -o "$T/o.exr" --stats "$T/$spp-$r.json" ||
					exit 1
			done
		done
		wall1= cpu1=
		for spp in $SPPS; do
			# The run with the median wall time, and its stages.
			line=$(for r in $(seq "$RUNS"); do
				jq -r '[.seconds.render_total, .seconds.rows, .seconds.clustering,
					.seconds.columns, .counts.edge_pixels, .counts.gather_points]
					| @tsv' "$T/$spp-$r.json"
			done | sort -g | sed -n "$(((RUNS + 1) / 2))p")
			cpu=$(for r in $(seq "$RUNS"); do
				awk '{ print $1 + $2 }' "$T/$spp-$r.cpu"
			done | sort -g | sed -n "$(((RUNS + 1) / 2))p")
			read -r tot rows clu cols edge pts <<<"$line"
			[ -z "$wall1" ] && wall1=$tot && cpu1=$cpu
			awk -v s="$name" -v z="$size" -v p="$spp" -v e="$edge" -v n="$((w * h))" \
				-v g="$pts" -v t="$tot" -v a="$rows" -v c="$clu" -v k="$cols" -v u="$cpu" \
				-v t1="$wall1" -v u1="$cpu1" \
				'BEGIN { printf "%-8s %-8s %4d %6.1f%% %8d %7.2f %6.2f %6.2f %6.2f %7.2f %5.2fx %5.2fx\n",
					s, z, p, 100 * e / n, g, t, a, c, k, u, t / t1, u / u1 }'
		done
	done
done
