#!/usr/bin/env bash
# Whole frames against POV-Ray 3.7 on the shared benchmark scene (/work/shared/bench):
# spheres.iv for ivray, spheres_noshadow.pov (shadowless light: the fair peer for a ray caster
# without shadow rays) for POV-Ray, 1024×1024, whole process, all in the same run.
#
#   bench/pov_compare.sh                 # 5 interleaved rounds (+1 warm-up): medians, ratios
#   RUNS=9 SIZE=512 bench/pov_compare.sh
#
# Commands timed:
#   1 spp:   povray +Ispheres_noshadow.pov +O… +W1024 +H1024 -D -A +WT2
#            ivray render spheres.iv -o … --size 1024x1024 --threads 2 -q
#   ~16 spp: povray … -D +A0.0 +AM1 +R4 +WT2   (threshold 0: every pixel is supersampled, 4×4
#            samples + the centre: POV-Ray reports 17 rays a pixel)
#            ivray render … --spp 16 --sampler jittered -q
# The rounds are interleaved (round 0 is a warm-up and not counted): on a shared machine the
# load changes by the second, and interleaving lets every command see the same mix of it. Each
# round times each command once, with hyperfine (-N, one run) when it is installed, else with
# GNU time. Wall time is what a user waits for; user + system CPU time is reported beside it,
# being far less sensitive to other processes.
# Then one run of each with its own phase times (ivray --stats, POV-Ray's "Trace Time" and ray
# count), and a check that both 1-spp images show the same scene: the masks of non-background
# pixels are compared (needs python3 with Pillow and numpy); the images stay in $OUT.
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/.." && pwd)
BENCH=${BENCH:-/work/shared/bench}
RUNS=${RUNS:-5}
SIZE=${SIZE:-1024}
OUT=${OUT:-/tmp/ivray-bench/pov}
IVRAY=${IVRAY:-${CARGO_TARGET_DIR:-$ROOT/target}/release/ivray}
THREADS=${THREADS:-2}

. "$ROOT/bench/lib.sh"
need_povray_and_ivray
mkdir -p "$OUT"
# POV-Ray resolves the scene relative to the working folder; copy it so that the shared folder
# may stay read-only.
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

echo "# machine: $(nproc) CPUs, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), load $(cut -d' ' -f1-3 /proc/loadavg) at start"
commit=$(ivray_commit)
echo "# $(povray --version 2>&1 | grep -m1 POV-Ray); ivray at $commit"

timed_rounds 0 "$RUNS"

PYTHONPATH="$ROOT/bench" python3 - "$OUT" "$RUNS" <<'PY'
import sys
from rounds import load
wall, cpu, med, cmed = load(sys.argv[1], int(sys.argv[2]))
for sp, (p, i) in {"1 spp": ("pov_1spp", "ivray_1spp"), "~16 spp": ("pov_17spp", "ivray_16spp")}.items():
    r, rc = med[p] / med[i], cmed[p] / cmed[i]
    ratios = sorted(a / b for a, b in zip(wall[p], wall[i]))
    print(f"{sp}: POV-Ray {med[p]:.3f} s / ivray {med[i]:.3f} s = {r:.2f}x wall "
          f"(same-round ratios {ratios[0]:.2f}-{ratios[-1]:.2f}), {rc:.2f}x CPU time "
          f"(bar 4x: {'met' if r >= 4 else 'MISSED'})")
PY

echo
echo "# phase times of one run each"
"$IVRAY" render "$BENCH/spheres.iv" -o "$OUT/ivray_1spp.png" --size "$S" --threads "$THREADS" -q --stats 2>&1 | grep -E '^(read|lower|bvh|render|write|rays) '
"$IVRAY" render "$BENCH/spheres.iv" -o "$OUT/ivray_16spp.png" --size "$S" --threads "$THREADS" -q --stats --spp 16 --sampler jittered 2>&1 | grep -E '^(render|rays) '
for a in "-A" "+A0.0 +AM1 +R4"; do
  # shellcheck disable=SC2086
  echo "povray $a: $($POV +O"$OUT/pov_check.png" $a 2>&1 | tr '\r' '\n' | grep -E '^ *(Trace Time|Rays:)' | sed 's/  */ /g' | tr '\n' ';')"
done

echo
echo "# same scene? non-background pixel masks of the 1-spp images (top-left pixel is background in both)"
python3 - "$OUT/pov_1spp.png" "$OUT/ivray_1spp.png" <<'PY' || echo "(image check skipped: needs Pillow and numpy)"
import sys
import numpy as np
from PIL import Image
p, i = (np.asarray(Image.open(f).convert("RGB")).astype(int) for f in sys.argv[1:3])
if p.shape != i.shape:
    sys.exit(f"sizes differ: {p.shape} vs {i.shape}")
pm = np.abs(p - p[0, 0]).sum(-1) > 6
im = np.abs(i - i[0, 0]).sum(-1) > 6
print(f"coverage POV-Ray {pm.mean():.4f}, ivray {im.mean():.4f}; masks differ on {(pm != im).mean() * 100:.3f} % of pixels")
PY
echo "images: $OUT/{pov_1spp,ivray_1spp,pov_17spp,ivray_16spp}.png"
