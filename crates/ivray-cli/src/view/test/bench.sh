#!/usr/bin/env bash
# Times the steps `ivray view`'s page asks for: a moving frame (200×150, 1 spp) and the full-size
# ladder (800×600 at 1, 4 and 16 spp), under phong and raytrace. Prints the median of three
# server-side render times (the X-Ivray-Render-Ms header: the render alone, without the PNG).
# Usage, from the repository root after `cargo build --release -p ivray-cli`:
#   crates/ivray-cli/src/view/test/bench.sh SCENE [PORT]
set -euo pipefail
scene=$1
port=${2:-8111}
target/release/ivray view "$scene" --port "$port" >/dev/null 2>&1 &
pid=$!
trap 'kill $pid' EXIT
for _ in $(seq 50); do
    curl -s -o /dev/null "http://127.0.0.1:$port/" && break
    sleep 0.2
done
for s in phong raytrace; do
    for q in "width=200&height=150&spp=1" "width=800&height=600&spp=1" \
             "width=800&height=600&spp=4" "width=800&height=600&spp=16"; do
        ms=$(for _ in 1 2 3; do
                 curl -s -o /dev/null -D - "http://127.0.0.1:$port/render?$q&shading=$s" |
                     tr -d '\r' | awk -F': ' 'tolower($1) == "x-ivray-render-ms" { print $2 }'
             done | sort -n | sed -n 2p)
        echo "$scene $s $q: $ms ms"
    done
done
