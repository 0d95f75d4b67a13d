#!/usr/bin/env bash
# Smoke test of bench/embree_compare.py's --json contract on ivray's side (no Embree needed):
# the quick --ivray-only mode on one sample and a tiny scaling sphere, with the trace_dump
# given as $1 (default: the debug build `cargo test --workspace` leaves), then an independent
# check that every case holds the fields the issue names, ivray's as positive figures and
# Embree's as null. Fails loudly (non-zero exit, message) on anything missing.
set -euo pipefail
cd "$(dirname "$0")/.."
target=${CARGO_TARGET_DIR:-target}
bin=${1:-$target/debug/examples/trace_dump}
if [ ! -x "$bin" ]; then
    cargo build -p ivray --example trace_dump
fi
if [ ! -f /usr/share/inventor/data/models/household/teapot.iv ]; then
    echo "embree_compare_smoke: /usr/share/inventor/data/models missing (apt-get install inventor-data)" >&2
    exit 1
fi
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
python3 bench/embree_compare.py --ivray-only --trace-dump "$bin" --scene household/teapot.iv \
    --rounds 1 --reps 1 --build-reps 1 --no-mesh1m --size 64x64 --scaling --scaling-rings 12 \
    --work "$out/work" --json "$out/o.json" >"$out/table.md" 2>"$out/log" ||
    { cat "$out/log" >&2; exit 1; }
python3 - "$out/o.json" <<'PY'
import json, sys
from pathlib import Path
cases = json.loads(Path(sys.argv[1]).read_text())
scaling = json.loads(Path(sys.argv[1]).with_suffix(".scaling.json").read_text())
ivray = ["ivray_single", "ivray_packet", "ivray_occluded", "ivray_random", "build_ivray_ms"]
embree = ["embree_single", "embree_packet8", "embree_packet16", "embree_occluded", "embree_random",
          "build_embree_ms"]
bad = []
if not cases:
    bad.append("no cases")
for c in cases:
    if c.get("case") != "household/teapot.iv":
        bad.append(f"case {c.get('case')!r}")
    for k in ivray:
        if not (isinstance(c.get(k), (int, float)) and c[k] > 0):
            bad.append(f"{k} = {c.get(k)!r}")
    for k in embree:
        if k not in c or c[k] is not None:
            bad.append(f"{k} = {c.get(k, 'missing')!r} (want null with --ivray-only)")
    if not c.get("shadow_rays") or c.get("random_rays") != c.get("rays"):
        bad.append(f"rays: {c.get('rays')}, shadow {c.get('shadow_rays')}, random {c.get('random_rays')}")
if len(scaling) != 1 or not scaling[0].get("ivray_single_ns", 0) > 0:
    bad.append(f"scaling rows: {scaling!r}")
if bad:
    sys.exit("embree_compare_smoke: " + "; ".join(bad))
print(f"embree_compare_smoke: ok ({len(cases)} case, {len(scaling)} scaling row)")
PY
