#!/usr/bin/env bash
# Interleaved A/B of two trace_dump builds (say, two commits' BVH builders) on the same dumps:
#   bench/build_ab.sh OLD_TRACE_DUMP NEW_TRACE_DUMP DUMP_DIR... [ROUNDS=2 REPS=5 in the env]
# Each round runs OLD then NEW on every dump folder (made by `trace_dump --dump`), pinned to
# one core (`taskset -c 0`) and on all cores, and prints build time, peak build memory and
# single-ray throughput (wall and per CPU second) as `key value` pairs on one line a run.
set -euo pipefail
if [ $# -lt 3 ]; then
    echo "usage: $0 OLD_TRACE_DUMP NEW_TRACE_DUMP DUMP_DIR..." >&2
    exit 2
fi
old=$1 new=$2
shift 2
keys='^(build_ms|build_cpu_ms|build_peak_rss_bytes|trace1_mrays|trace1_cpu_mrays) '
for d in "$@"; do
    for round in $(seq "${ROUNDS:-2}"); do
        for side in old new; do
            bin=$old
            [ "$side" = new ] && bin=$new
            echo "$d $side pinned $(taskset -c 0 "$bin" --raw "$d" --reps "${REPS:-5}" | grep -E "$keys" | tr '\n' ' ')"
            echo "$d $side all $("$bin" --raw "$d" --reps "${REPS:-5}" | grep -E "$keys" | tr '\n' ' ')"
        done
    done
done
