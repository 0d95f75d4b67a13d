#!/usr/bin/env bash
# ivray's picture next to Coin3D's OpenGL picture of the viewer's default view, per sample.
#
#   tools/coin-gl-diff.sh                  all sample models
#   tools/coin-gl-diff.sh chess,simple     only models whose name contains one of these
#
# Coin's side (tools/coingl): viewAll camera, headlight (0.2, -0.2, -0.98) in camera space,
# black background, 256x256, Mesa's software GL under Xvfb. ivray renders the same camera
# (--eye/--look-at/--up/--fov, default phong model, 1 sample per pixel) and its own default
# view. Figures per model: silhouette IoU with one pixel of slack, median per-channel colour
# difference over the pixels both cover, the same against Coin without text/lines/textures,
# and the framing of ivray's default view (crates/ivray-cli/tests/coin_gl.rs explains each).
#
# Needs: apt-get install -y libcoin-dev g++ xvfb xauth libgl1-mesa-dri (and inventor-data).
# Measures the release build of ivray (built here with cargo build --release -p ivray-cli);
# IVRAY_BIN=path measures another binary.
# Writes target/coin-gl/: coin-gl.tsv (the table; table.md has it in Markdown), summary.txt (how many pass each bar),
# index.html and MODEL.png (Coin | ivray | difference | ivray's default view), sheet.png
# (all Coin | ivray pairs at half size), MODEL/ (the pictures, ivray's command lines, and
# Coin's cached output: it depends only on the model and coingl's source, so a re-run after
# an ivray change costs ivray's time only).
# IVRAY_COIN_GL_SGI=1 tools/coin-gl-diff.sh: Coin's diffuse colours clamped to [0, 1] first, as
# SGI's Inventor drew them (Coin wraps 1.7 around to 0.69); output in target/coin-gl-sgi/.
# Exits non-zero when fewer than 95 % of the models pass a bar (the table is written anyway).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
. tools/lib.sh

if [ $# -gt 0 ]; then
  export IVRAY_COIN_GL_FILTER="$1"
fi
if [ ! -f /usr/include/Inventor/SoDB.h ]; then
  echo "coin-gl-diff: Coin3D is missing: apt-get install -y libcoin-dev g++ xvfb xauth libgl1-mesa-dri" >&2
  exit 1
fi
IVRAY_COINGL="$(tools/coingl/build.sh)"
export IVRAY_COINGL
if [ -z "${IVRAY_BIN:-}" ]; then
  cargo build --release -p ivray-cli
  IVRAY_BIN="${CARGO_TARGET_DIR:-$root/target}/release/ivray"
fi
export IVRAY_BIN

test_cmd=(cargo test -p ivray-cli --test coin_gl -- --ignored --nocapture --test-threads 1)
with_display coin-gl-diff "${test_cmd[@]}"
