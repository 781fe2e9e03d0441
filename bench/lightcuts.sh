#!/bin/bash
# bench/lightcuts.sh BUILD [SCENES...] -- lightcuts at its 2 % threshold
# against MRCS at equal error.  Per scene, with build/bench/bench_seeds
# (one VPL set, seed 1; the method's seed runs 1..SEEDS; one reference,
# cached under $OUT): lightcuts, and MRCS at a ladder of budgets (rows:
# columns).  Prints bench_seeds' summaries, then MRCS's time at lightcuts'
# median error, interpolated in log-log between the two budgets around it
# (medians over the seeds).  Environment: W, H (160x120), VPLS (20000),
# SEEDS (3), OUT (build/bench-out/lightcuts), LADDER ("100:300 300:900
# 600:1800").  Timings are wall seconds: run it under nice, alone if you can.
set -euo pipefail
B=${1:-build}; shift || true
SCENES=${*:-cornell temple grandcentral}
W=${W:-160}; H=${H:-120}; VPLS=${VPLS:-20000}; SEEDS=${SEEDS:-3}
OUT=${OUT:-build/bench-out/lightcuts}
LADDER=${LADDER:-"100:300 300:900 600:1800"}
mkdir -p "$OUT"
# "median_error seconds_per_render" from a bench_seeds summary line
summary() { sed -n 's/.*median \([0-9.]*\) mean.* \([0-9.]*\) s per render/\1 \2/p'; }
for s in $SCENES; do
	ref="$OUT/ref-$s-${W}x$H-$VPLS.exr"
	bs() { "$B/bench/bench_seeds" "$s" --vpls "$VPLS" --width "$W" --height "$H" \
		--seeds "$SEEDS" --ref "$ref" "$@" 2>/dev/null; }
	bs --method lightcuts | tee "$OUT/$s-lightcuts.txt"
	read -r le lt < <(tail -1 "$OUT/$s-lightcuts.txt" | summary)
	prev=""
	for rc in $LADDER; do
		r=${rc%:*}; c=${rc#*:}
		bs --method mrcs --rows "$r" --columns "$c" | tee "$OUT/$s-mrcs-$r.txt"
		read -r me mt < <(tail -1 "$OUT/$s-mrcs-$r.txt" | summary)
		if [ -n "$prev" ]; then
			read -r pe pt <<< "$prev"
			awk -v pt="$pt" -v pe="$pe" -v mt="$mt" -v me="$me" -v le="$le" -v lt="$lt" -v s="$s" \
				'BEGIN { if ((pe - le) * (me - le) <= 0 && pe != me) {
					f = (log(le) - log(pe)) / (log(me) - log(pe));
					t = exp(log(pt) + f * (log(mt) - log(pt)));
					printf "%s: MRCS at lightcuts median error %.4f: %.2f s; lightcuts %.2f s (MRCS / lightcuts %.2fx)\n",
						s, le, t, lt, t / lt } }'
		fi
		prev="$me $mt"
		best="$me $mt $rc"
	done
	read -r be bt brc <<< "$best"
	awk -v be="$be" -v le="$le" 'BEGIN { exit !(be > le) }' &&
		echo "$s: MRCS does not reach lightcuts' median error $le on the ladder" \
			"(at $brc: $be in $bt s; lightcuts $lt s)"
done
