#!/usr/bin/env bash
# Interleaved build times of two trace_dump builds and Embree on the same dumps, on all cores
# and pinned to one (`taskset -c 0`):
#   bench/build_vs_embree.sh OLD_TRACE_DUMP NEW_TRACE_DUMP WORK_DIR [ROUNDS=7 in the env]
# WORK_DIR is embree_compare.py's work folder: the dumps (one folder a case, made by its run)
# and its compiled `embree_direct` C loop. Each round runs OLD, NEW and Embree on all cores,
# then the three pinned, for every case (9 builds a call, 3 for mesh1m; each prints the
# median), and the summary gives the medians and the medians of the per-round ratios.
set -euo pipefail
if [ $# -ne 3 ]; then
    echo "usage: $0 OLD_TRACE_DUMP NEW_TRACE_DUMP WORK_DIR" >&2
    exit 2
fi
old=$1 new=$2 work=$3
embree=$work/embree_direct
out=$(mktemp)
trap 'rm -f "$out"' EXIT
ms() { awk '/^build_ms/{print $2}'; }
for d in household_teapot scenes_chesschairs geography_earth vehicles_kittyHawk robots_robotcop mesh1m; do
    [ -d "$work/$d" ] || continue
    reps=9
    [ "$d" = mesh1m ] && reps=3
    for round in $(seq "${ROUNDS:-7}"); do
        o=$("$old" --raw "$work/$d" --build-only --reps $reps | ms)
        n=$("$new" --raw "$work/$d" --build-only --reps $reps | ms)
        e=$("$embree" "$work/$d" $reps | ms)
        op=$(taskset -c 0 "$old" --raw "$work/$d" --build-only --reps $reps | ms)
        np=$(taskset -c 0 "$new" --raw "$work/$d" --build-only --reps $reps | ms)
        ep=$(taskset -c 0 "$embree" "$work/$d" $reps | ms)
        echo "$d $round $o $n $e $op $np $ep" | tee -a "$out"
    done
done
python3 - "$out" <<'EOF'
import collections, statistics, sys
runs = collections.defaultdict(list)
for line in open(sys.argv[1]):
    p = line.split()
    runs[p[0]].append([float(x) for x in p[2:8]])
print("| case (rounds) | all cores ms: old / new / Embree | new ÷ old | new ÷ Embree "
      "| one core ms: old / new / Embree | new ÷ old | new ÷ Embree |")
print("|---|---:|---:|---:|---:|---:|---:|")
for case, v in runs.items():
    m = lambda i: statistics.median(x[i] for x in v)
    r = lambda i, j: statistics.median(x[i] / x[j] for x in v)
    print(f"| {case} ({len(v)}) | {m(0):.1f} / {m(1):.1f} / {m(2):.1f} | {r(1, 0):.2f}× "
          f"| {r(1, 2):.2f}× | {m(3):.1f} / {m(4):.1f} / {m(5):.1f} | {r(4, 3):.2f}× "
          f"| {r(4, 5):.2f}× |")
EOF
