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

# Coin tessellates NURBS surfaces through GLU, which needs a GL context: without an X display
# it crashes on household/teapot.iv and scenes/glider.iv.
if [ -n "${DISPLAY:-}" ]; then
  "${test_cmd[@]}"
else
  if ! command -v xvfb-run >/dev/null; then
    echo "coin-diff: no DISPLAY and no xvfb-run: apt-get install -y xvfb xauth" >&2
    exit 1
  fi
  xvfb-run -a -s "-screen 0 640x480x24 +iglx" "${test_cmd[@]}"
fi
