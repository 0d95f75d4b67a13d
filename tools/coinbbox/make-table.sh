#!/usr/bin/env bash
# Rebuilds crates/ivray/tests/data/coin-view-boxes.tsv: Coin3D's SoGetBoundingBoxAction box of
# every SGI sample model, the oracle of crates/ivray/tests/view_box.rs.
# Needs: apt-get install -y libcoin-dev g++ inventor-data
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
models=/usr/share/inventor/data/models
out="${CARGO_TARGET_DIR:-$root/target}/coinbbox"
mkdir -p "$out"
g++ -std=c++14 -O2 -Wall -Wextra "$here/coinbbox.cpp" -o "$out/coinbbox" -lCoin
cd "$models"
{
  echo "# Coin3D $(dpkg-query -W -f='${Version}' libcoin80t64 2>/dev/null || dpkg-query -W -f='${Version}' libcoin-dev) SoGetBoundingBoxAction boxes; made by tools/coinbbox/make-table.sh"
  find . -name '*.iv' | sed 's|^\./||' | sort | xargs "$out/coinbbox" 2>/dev/null
} > "$root/crates/ivray/tests/data/coin-view-boxes.tsv"
echo "wrote crates/ivray/tests/data/coin-view-boxes.tsv"
