#!/usr/bin/env bash
# The whole test suite with what it needs: installs SGI's sample models and tools
# (inventor-data, inventor-clients) when they are missing, then runs `cargo test --workspace`
# (extra arguments are passed on), the smoke test of bench/embree_compare.py --json, the
# browser test of `ivray view` and the Python module's tests (tools/test-python.sh).
# README's test command; .ci/run calls it.
set -euo pipefail
cd "$(dirname "$0")/.."

if [ ! -d /usr/share/inventor/data/models ] || ! command -v ivcat >/dev/null 2>&1; then
    sudo=""
    if [ "$(id -u)" -ne 0 ]; then
        sudo="sudo"
    fi
    export DEBIAN_FRONTEND=noninteractive
    $sudo apt-get update
    $sudo apt-get install -y inventor-data inventor-clients
fi

cargo test --workspace "$@"
# The benchmark script's --json contract, ivray's side (bench/embree_compare_smoke.sh).
bench/embree_compare_smoke.sh
# The browser test of `ivray view` (installs chromium when missing), on the binary just built.
crates/ivray-cli/src/view/test/run.sh
exec tools/test-python.sh
