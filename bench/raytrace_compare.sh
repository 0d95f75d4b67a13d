#!/usr/bin/env bash
# Recursive ray tracing (ivray -s raytrace) against POV-Ray 3.7 on the shared benchmark scenes
# (/work/shared/bench), 1024×1024, ~16 samples a pixel, whole process, all in the same run:
#   spheres: spheres.iv / spheres.pov, one point light with shadows (camera + shadow rays)
#   glass:   glass.iv / glass.pov, the same with every fifth sphere a mirror and the next one
#            glass (shadows, reflection, refraction; POV-Ray max_trace_level 6 = ivray
#            --max-depth 5: the primary ray and up to five bounces)
#
#   bench/raytrace_compare.sh                 # 3 interleaved rounds (+1 warm-up): medians, ratios
#   RUNS=5 SIZE=512 THREADS=2 bench/raytrace_compare.sh
#   MITSUBA=1 bench/raytrace_compare.sh       # also Mitsuba 3 llvm_ad_rgb on spheres (render time)
#   IVRAY=/bin/true NO_BUILD=1 RUNS=1 SIZE=256 bench/raytrace_compare.sh   # the POV-Ray side only
#
# Commands timed (SIZE and THREADS as set):
#   povray +Ispheres.pov +O… +W1024 +H1024 -D +A0.0 +AM1 +R4 +WT2
#   ivray render spheres.iv -o … --size 1024x1024 --threads 2 --spp 16 --sampler jittered
#         -s raytrace --max-depth 5 -q
#   povray +Iglass.pov … (same flags)
#   ivray render glass.iv … (same flags)
# POV-Ray with threshold 0 supersamples every pixel, 4×4 samples + the first-pass ray (it
# reports ~17 camera rays a pixel); ivray traces 16 jittered samples a pixel.
# At 1024² with 2 threads one round takes about 35 s of POV-Ray alone (spheres ≈ 12 s, glass
# ≈ 22 s on a 2-core AMD EPYC), so the default 3 rounds + warm-up take 2–3 minutes.
# The rounds are interleaved: on a shared machine the load changes by the second, and
# interleaving lets every command see the same mix of it. Round 0 is the warm-up, not counted:
# each command is run once directly, with ivray --stats and POV-Ray's statistics kept, and those
# are printed at the end (render time, ray counts by kind). Each timed round times each command
# once with hyperfine (-N, one run) when it is installed, else with GNU time. Wall time is what
# a user waits for; user + system CPU time is reported beside it, being far less sensitive to
# other processes.
# With MITSUBA=1, mitsuba_bench.py (integrator direct, one emitter sample: a camera ray and a
# shadow ray a sample, the work of spheres -s raytrace) renders spheres at 16 spp; its warm
# median is printed beside the median ivray --stats render time of three runs. It needs
# `pip install mitsuba` and Debian's libllvm19 (DRJIT_LIBLLVM_PATH, set here when unset).
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/.." && pwd)
BENCH=${BENCH:-/work/shared/bench}
RUNS=${RUNS:-3}
SIZE=${SIZE:-1024}
OUT=${OUT:-/tmp/ivray-bench/raytrace}
IVRAY=${IVRAY:-${CARGO_TARGET_DIR:-$ROOT/target}/release/ivray}
THREADS=${THREADS:-2}
SPP=16
MAX_DEPTH=5

. "$ROOT/bench/lib.sh"
need_povray_and_ivray
mkdir -p "$OUT"
# POV-Ray resolves the scene relative to the working folder; copy it so that the shared folder
# may stay read-only.
cp "$BENCH/spheres.pov" "$BENCH/glass.pov" "$OUT/"
cd "$OUT"

S=${SIZE}x${SIZE}
POVFLAGS="+W$SIZE +H$SIZE -D +A0.0 +AM1 +R4 +WT$THREADS"
IVFLAGS="--size $S --threads $THREADS --spp $SPP --sampler jittered -s raytrace --max-depth $MAX_DEPTH -q"
# ivray lights its scenes as Inventor viewers do, with the scene's point light and the
# viewer's headlight (two shadow rays a hit); the *_1light runs turn the headlight off, so that
# they have the one light POV-Ray's scenes (and Mitsuba's) have.
names=(pov_spheres ivray_spheres ivray_spheres_1light pov_glass ivray_glass ivray_glass_1light)
cmds=(
  "povray +Ispheres.pov +O$OUT/pov_spheres.png $POVFLAGS"
  "$IVRAY render $BENCH/spheres.iv -o $OUT/ivray_spheres.png $IVFLAGS"
  "$IVRAY render $BENCH/spheres.iv -o $OUT/ivray_spheres_1light.png $IVFLAGS --no-headlight"
  "povray +Iglass.pov +O$OUT/pov_glass.png $POVFLAGS"
  "$IVRAY render $BENCH/glass.iv -o $OUT/ivray_glass.png $IVFLAGS"
  "$IVRAY render $BENCH/glass.iv -o $OUT/ivray_glass_1light.png $IVFLAGS --no-headlight"
)

echo "# machine: $(nproc) CPUs, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), load $(cut -d' ' -f1-3 /proc/loadavg) at start"
commit=$(ivray_commit)
echo "# $(povray --version 2>&1 | grep -m1 POV-Ray); ivray at $commit; ${SIZE}², $SPP spp, $THREADS threads"

# Round 0: warm-up, each command once with its own statistics kept.
for i in "${!names[@]}"; do
  extra=()
  [[ ${names[$i]} == ivray_* ]] && extra=(--stats)
  # shellcheck disable=SC2086 # the command lines are meant to be split into words
  ${cmds[$i]} "${extra[@]}" >/dev/null 2>"$OUT/${names[$i]}.stats.txt" ||
    { echo "${names[$i]} failed:" >&2; tail -5 "$OUT/${names[$i]}.stats.txt" >&2; exit 1; }
done
echo "round 0 (warm-up) of $RUNS done" >&2

timed_rounds 1 "$RUNS"

PYTHONPATH="$ROOT/bench" python3 - "$OUT" "$RUNS" <<'PY'
import sys
from rounds import load
wall, cpu, med, cmed = load(sys.argv[1], int(sys.argv[2]))
for scene in ("spheres", "glass"):
    for suffix, what in (("", "headlight + point light"), ("_1light", "point light only")):
        p, i = f"pov_{scene}", f"ivray_{scene}{suffix}"
        if med[i] <= 0 or cmed[i] <= 0:
            print(f"{scene}: POV-Ray {med[p]:.3f} s (ivray time is zero: no ratio)")
            continue
        ratios = sorted(a / b for a, b in zip(wall[p], wall[i]))
        print(f"{scene} ({what}): POV-Ray {med[p]:.3f} s / ivray {med[i]:.3f} s = "
              f"{med[p] / med[i]:.2f}x wall (same-round ratios {ratios[0]:.2f}-{ratios[-1]:.2f}), "
              f"{cmed[p] / cmed[i]:.2f}x CPU time")
PY

echo
echo "# statistics of the warm-up run of each (ivray --stats; POV-Ray's trace time and ray counts)"
for scene in spheres spheres_1light glass glass_1light; do
  echo "ivray $scene: $(grep -iE '^render |rays' "$OUT/ivray_$scene.stats.txt" | sed 's/  */ /g' | tr '\n' ';')"
  [[ $scene == *_1light ]] && continue
  echo "povray $scene: $(tr '\r' '\n' <"$OUT/pov_$scene.stats.txt" |
    grep -E '^ *(Trace Time|Rays:|Shadow Ray Tests|Reflected Rays|Refracted Rays|Transmitted Rays)' |
    sed 's/  */ /g' | tr '\n' ';')"
done

if [ "${MITSUBA:-0}" = 1 ]; then
  echo
  echo "# Mitsuba 3 (llvm_ad_rgb, integrator direct, $SPP spp) vs ivray -s raytrace, spheres, render time only"
  if [ -z "${DRJIT_LIBLLVM_PATH:-}" ] && [ -e /usr/lib/x86_64-linux-gnu/libLLVM.so.19.1 ]; then
    export DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1
  fi
  python3 "$BENCH/mitsuba/mitsuba_bench.py" --variant llvm_ad_rgb --scene spheres --spp "$SPP" \
    --threads "$THREADS" --res "$SIZE" 2>&1 | grep RESULT || echo "(mitsuba run failed: pip install mitsuba; apt-get install libllvm19)"
  for k in 1 2; do
    ms=()
    for _ in 1 2 3; do
      # shellcheck disable=SC2086
      ms+=("$(${cmds[$k]} --stats 2>&1 | awk '$1 == "render" { print $2 }')")
    done
    echo "${names[$k]} -s raytrace render ms (3 runs): ${ms[*]}; median $(printf '%s\n' "${ms[@]}" | sort -g | sed -n 2p) ms"
  done
fi

echo "images: $OUT/{pov_spheres,ivray_spheres,ivray_spheres_1light,pov_glass,ivray_glass,ivray_glass_1light}.png"
