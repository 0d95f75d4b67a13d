#!/usr/bin/env bash
# The browser test of `ivray view` (browser-test.mjs): installs what it needs when missing
# (Debian's chromium, with sudo unless root; playwright-core from package-lock.json), then runs
# it against $CARGO_TARGET_DIR/debug/ivray (default target/; or $IVRAY_BIN). tools/test.sh runs it after `cargo test`,
# which builds that binary. Skipped, loudly, only where chromium cannot be installed.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
cd "$here"

sudo=""
if [ "$(id -u)" -ne 0 ]; then
    sudo="sudo"
fi
if [ ! -x "${CHROMIUM:-/usr/bin/chromium}" ]; then
    echo "view browser test: installing Debian's chromium" >&2
    if ! { DEBIAN_FRONTEND=noninteractive $sudo apt-get update -q &&
           DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q chromium; } >&2; then
        echo "##################################################################" >&2
        echo "## view browser test SKIPPED: chromium cannot be installed here ##" >&2
        echo "## (apt-get install chromium failed); the viewer is untested    ##" >&2
        echo "## in a browser on this machine.                                ##" >&2
        echo "##################################################################" >&2
        exit 0
    fi
fi
if ! command -v node >/dev/null 2>&1 || ! command -v npm >/dev/null 2>&1; then
    echo "view browser test: installing Node.js and npm" >&2
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q nodejs npm >&2
fi
if [ ! -f node_modules/playwright-core/package.json ]; then
    npm ci --no-audit --no-fund >&2
fi
exec node browser-test.mjs
