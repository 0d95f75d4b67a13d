#!/usr/bin/env bash
# Differential visibility check of ivray against Coin3D's SoRayPickAction.
#
#   tools/coin-diff.sh                 all sample models, all views
#   tools/coin-diff.sh chess,simple    only models whose name contains one of these
#   IVRAY_COIN_DIFF_VIEWS=viewall,inside tools/coin-diff.sh    only these views
#
# Needs: apt-get install -y libcoin-dev g++ xvfb xauth (and inventor-data for the models).
# Writes target/coin-diff/coin-diff.tsv and, per model, the Coin and ivray depth images.
# Coin's results are cached in target/coin-diff/MODEL/ (they depend only on the model, the
# views and the coinpick binary), so a re-run after an ivray change costs ivray's time only.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
. tools/lib.sh

if [ $# -gt 0 ]; then
  export IVRAY_COIN_DIFF_FILTER="$1"
fi

if [ ! -f /usr/include/Inventor/SoDB.h ]; then
  echo "coin-diff: Coin3D is missing: apt-get install -y libcoin-dev g++ xvfb xauth" >&2
  exit 1
fi
IVRAY_COINPICK="$(tools/coinpick/build.sh)"
export IVRAY_COINPICK

test_cmd=(cargo test -p ivray-cli --test coin_diff -- --ignored --nocapture --test-threads 1)
with_display coin-diff "${test_cmd[@]}"
