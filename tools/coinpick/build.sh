#!/usr/bin/env bash
# Builds tools/coinpick/coinpick.cpp into target/coinpick/coinpick (never committed).
# Needs Debian's libcoin-dev and g++:  apt-get install -y libcoin-dev g++
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
out="${CARGO_TARGET_DIR:-$root/target}/coinpick"
mkdir -p "$out"
if [ ! -f /usr/include/Inventor/SoDB.h ]; then
  echo "coinpick/build.sh: Coin3D headers missing: apt-get install -y libcoin-dev" >&2
  exit 1
fi
src="$here/coinpick.cpp"
bin="$out/coinpick"
if [ -x "$bin" ] && [ "$bin" -nt "$src" ] && [ "$bin" -nt "$0" ]; then
  echo "$bin"
  exit 0
fi
g++ -std=c++14 -O2 -Wall -Wextra -Wno-unused-parameter "$src" -o "$bin.tmp" -lCoin
mv "$bin.tmp" "$bin"
echo "$bin"
