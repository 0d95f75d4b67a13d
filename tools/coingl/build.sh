#!/usr/bin/env bash
# Builds tools/coingl/coingl.cpp into target/coingl/coingl (never committed) and prints its path.
# Needs Debian's libcoin-dev and g++:  apt-get install -y libcoin-dev g++
# (running it needs an X display with GLX: xvfb xauth and Mesa's libgl1-mesa-dri).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
out="${CARGO_TARGET_DIR:-$root/target}/coingl"
mkdir -p "$out"
if [ ! -f /usr/include/Inventor/SoOffscreenRenderer.h ]; then
  echo "coingl/build.sh: Coin3D headers missing: apt-get install -y libcoin-dev" >&2
  exit 1
fi
src="$here/coingl.cpp"
bin="$out/coingl"
if [ -x "$bin" ] && [ "$bin" -nt "$src" ] && [ "$bin" -nt "$0" ]; then
  echo "$bin"
  exit 0
fi
g++ -std=c++14 -O2 -Wall -Wextra -Wno-unused-parameter "$src" -o "$bin.tmp" -lCoin -lGL -lX11
mv "$bin.tmp" "$bin"
echo "$bin"
