#!/usr/bin/env bash
# Whole frames against POV-Ray 3.7 on the shared benchmark scene (/work/shared/bench):
# spheres.iv for ivray, spheres_noshadow.pov (shadowless light: the fair peer for a ray caster
# without shadow rays) for POV-Ray, 1024×1024, whole process, all in the same run.
#
#   bench/pov_compare.sh                 # 5 runs each (+1 warm-up), medians and ratios
#   RUNS=9 SIZE=512 bench/pov_compare.sh
#
# Commands timed (hyperfine -N, or a date loop when hyperfine is missing):
#   1 spp:   povray +Ispheres_noshadow.pov +O… +W1024 +H1024 -D -A +WT2
#            ivray render spheres.iv -o … --size 1024x1024 -q
#   ~16 spp: povray … -D +A0.0 +AM1 +R4 +WT2   (threshold 0: every pixel gets 4×4 + 1 = 17 samples)
#            ivray render … --spp 16 --sampler jittered -q
# Then one run of each with its own phase times (ivray --stats, POV-Ray's "Trace Time"), and a
# check that both 1-spp images show the same scene: the masks of non-background pixels are
# compared (needs python3 with Pillow and numpy); the images stay in $OUT for viewing.
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/.." && pwd)
BENCH=${BENCH:-/work/shared/bench}
RUNS=${RUNS:-5}
SIZE=${SIZE:-1024}
OUT=${OUT:-/tmp/ivray-bench/pov}
IVRAY=${IVRAY:-${CARGO_TARGET_DIR:-$ROOT/target}/release/ivray}
THREADS=${THREADS:-2}

command -v povray >/dev/null || { echo "povray is not installed (apt-get install povray)" >&2; exit 1; }
if [ "${NO_BUILD:-0}" != 1 ]; then
  (cd "$ROOT" && cargo build --release -p ivray-cli)
fi
[ -x "$IVRAY" ] || { echo "$IVRAY missing: cargo build --release -p ivray-cli" >&2; exit 1; }
mkdir -p "$OUT"
# POV-Ray resolves the scene relative to the working folder; copy it so that the folder can be
# read-only.
cp "$BENCH/spheres_noshadow.pov" "$OUT/"
cd "$OUT"

S=${SIZE}x${SIZE}
POV="povray +Ispheres_noshadow.pov +W$SIZE +H$SIZE -D +WT$THREADS"
names=(pov_1spp ivray_1spp pov_17spp ivray_16spp)
cmds=(
  "$POV +O$OUT/pov_1spp.png -A"
  "$IVRAY render $BENCH/spheres.iv -o $OUT/ivray_1spp.png --size $S --threads $THREADS -q"
  "$POV +O$OUT/pov_17spp.png +A0.0 +AM1 +R4"
  "$IVRAY render $BENCH/spheres.iv -o $OUT/ivray_16spp.png --size $S --threads $THREADS --spp 16 --sampler jittered -q"
)

echo "# machine: $(nproc) CPUs, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), load $(cut -d' ' -f1-3 /proc/loadavg)"
echo "# $(povray --version 2>&1 | grep -m1 POV-Ray); ivray at $(git -C "$ROOT" rev-parse --short HEAD)$(git -C "$ROOT" diff --quiet HEAD -- crates || echo ' + uncommitted changes in crates/')"

if command -v hyperfine >/dev/null; then
  args=()
  for i in "${!names[@]}"; do args+=(-n "${names[$i]}" "${cmds[$i]}"); done
  hyperfine -N -w 1 -r "$RUNS" --style basic --export-json "$OUT/times.json" "${args[@]}" >&2
else
  # Fallback: interleaved rounds, wall time from date.
  echo '{"results": [' > "$OUT/times.json"
  declare -A all
  for ((r = 0; r <= RUNS; r++)); do
    for i in "${!names[@]}"; do
      t0=$(date +%s.%N); ${cmds[$i]} >/dev/null 2>&1; t1=$(date +%s.%N)
      [ "$r" -gt 0 ] && all[${names[$i]}]+="$(echo "$t1 - $t0" | bc) "
    done
  done
  sep=
  for n in "${names[@]}"; do
    echo "$sep{\"command\": \"$n\", \"times\": [$(echo ${all[$n]} | tr ' ' ',')]}" >> "$OUT/times.json"; sep=,
  done
  echo ']}' >> "$OUT/times.json"
fi

python3 - "$OUT/times.json" <<'EOF'
import json, statistics, sys
res = {r["command"]: sorted(r["times"]) for r in json.load(open(sys.argv[1]))["results"]}
med = {k: statistics.median(v) for k, v in res.items()}
print("| command | runs | median s | min s | max s |")
print("|---|---:|---:|---:|---:|")
for k, v in res.items():
    print(f"| {k} | {len(v)} | {med[k]:.3f} | {v[0]:.3f} | {v[-1]:.3f} |")
print()
for sp, (p, i) in {"1 spp": ("pov_1spp", "ivray_1spp"), "~16 spp": ("pov_17spp", "ivray_16spp")}.items():
    r = med[p] / med[i]
    print(f"{sp}: POV-Ray {med[p]:.3f} s / ivray {med[i]:.3f} s = {r:.2f}x  (bar: 4x, {'met' if r >= 4 else 'MISSED'})")
EOF

echo
echo "# phase times of one run each"
"$IVRAY" render "$BENCH/spheres.iv" -o "$OUT/ivray_1spp.png" --size "$S" --threads "$THREADS" -q --stats 2>&1 | grep -E '^(read|lower|bvh|render|write|rays) '
"$IVRAY" render "$BENCH/spheres.iv" -o "$OUT/ivray_16spp.png" --size "$S" --threads "$THREADS" -q --stats --spp 16 --sampler jittered 2>&1 | grep -E '^(render|rays) '
for a in "-A" "+A0.0 +AM1 +R4"; do
  echo "povray $a: $($POV +O"$OUT/pov_check.png" $a 2>&1 | grep -E 'Parse Time|Trace Time' | sed 's/  */ /g' | tr '\n' ';')"
done

echo
echo "# same scene? non-background pixel masks of the 1-spp images (top-left pixel is background in both)"
python3 - "$OUT/pov_1spp.png" "$OUT/ivray_1spp.png" <<'EOF' || echo "(image check skipped: needs Pillow and numpy)"
import sys
import numpy as np
from PIL import Image
p, i = (np.asarray(Image.open(f).convert("RGB")).astype(int) for f in sys.argv[1:3])
if p.shape != i.shape:
    sys.exit(f"sizes differ: {p.shape} vs {i.shape}")
pm = np.abs(p - p[0, 0]).sum(-1) > 6
im = np.abs(i - i[0, 0]).sum(-1) > 6
print(f"coverage POV-Ray {pm.mean():.4f}, ivray {im.mean():.4f}; masks differ on {(pm != im).mean() * 100:.3f} % of pixels")
EOF
echo "images: $OUT/{pov,ivray}_{1,16,17}spp.png"
