#!/bin/bash
# bench/lightcuts.sh BUILD [SCENES...] -- lightcuts at its 2 % threshold
# against MRCS at equal error: for each scene, a reference (cached under
# $OUT), lightcuts with method seeds 1..SEEDS, and MRCS at a ladder of
# budgets (rows + 3x columns) with the same seeds; prints each render's
# time and relative RMS error, the medians, and MRCS's time at lightcuts'
# median error (log-log interpolation between the two budgets around it).
# Environment: W, H (160x120), VPLS (20000), SEEDS (3), OUT
# (build/bench-out/lightcuts), LADDER ("50:150 100:300 300:900 600:1800").
# Run it under nice on a shared machine; timings are wall seconds.
set -euo pipefail
B=${1:-build}; shift || true
SCENES=${*:-cornell temple grandcentral}
W=${W:-160}; H=${H:-120}; VPLS=${VPLS:-20000}; SEEDS=${SEEDS:-3}
OUT=${OUT:-build/bench-out/lightcuts}
LADDER=${LADDER:-"50:150 100:300 300:900 600:1800"}
mkdir -p "$OUT"
common="--vpls $VPLS --width $W --height $H --visibility raytrace"
# time (s) and error of one render: "T E"
one() {
	local out=$1; shift
	local t
	t=$("$B/lumatrix" render "$@" $common -o "$out" 2>&1 |
		sed -n 's/.*raytrace: \([0-9.]*\) s.*/\1/p' | tail -1)
	echo "$t $("$B/lumatrix" compare "$out" "$ref")"
}
med() { sort -g | awk '{a[NR]=$1} END {print (NR%2)? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2}'; }
for s in $SCENES; do
	ref="$OUT/ref-$s-${W}x$H-$VPLS.exr"
	[ -f "$ref" ] || "$B/lumatrix" render "$s" --method reference $common -o "$ref" 2>/dev/null
	: > "$OUT/$s.txt"
	for seed in $(seq 1 "$SEEDS"); do
		read -r t e < <(one "$OUT/lc-$s-$seed.exr" "$s" --method lightcuts --seed "$seed")
		echo "$s lightcuts seed $seed: $t s, error $e" | tee -a "$OUT/$s.txt"
		echo "lc $t $e" >> "$OUT/$s.dat"
	done
	for rc in $LADDER; do
		r=${rc%:*}; c=${rc#*:}
		for seed in $(seq 1 "$SEEDS"); do
			read -r t e < <(one "$OUT/mrcs-$s-$r-$seed.exr" "$s" --method mrcs --rows "$r" \
				--columns "$c" --seed "$((seed + 1))")
			echo "$s mrcs $r+$c seed $seed: $t s, error $e" | tee -a "$OUT/$s.txt"
			echo "m$r $t $e" >> "$OUT/$s.dat"
		done
	done
	lt=$(awk '$1=="lc"{print $2}' "$OUT/$s.dat" | med)
	le=$(awk '$1=="lc"{print $3}' "$OUT/$s.dat" | med)
	echo "$s lightcuts median: $lt s, error $le"
	prev=""
	for rc in $LADDER; do
		r=${rc%:*}
		mt=$(awk -v k="m$r" '$1==k{print $2}' "$OUT/$s.dat" | med)
		me=$(awk -v k="m$r" '$1==k{print $3}' "$OUT/$s.dat" | med)
		echo "$s mrcs $rc median: $mt s, error $me"
		if [ -n "$prev" ]; then
			read -r pt pe <<< "$prev"
			awk -v pt="$pt" -v pe="$pe" -v mt="$mt" -v me="$me" -v le="$le" -v lt="$lt" -v s="$s" \
				'BEGIN { if ((pe - le) * (me - le) <= 0 && pe != me) {
					f = (log(le) - log(pe)) / (log(me) - log(pe));
					t = exp(log(pt) + f * (log(mt) - log(pt)));
					printf "%s: MRCS at lightcuts error %.4f: %.2f s; lightcuts %.2f s (%.2fx)\n",
						s, le, t, lt, t / lt } }'
		fi
		prev="$mt $me"
	done
	rm -f "$OUT/$s.dat"
done
