#!/usr/bin/env bash
# The Python module's tests (python/), run by tools/test.sh after `cargo test --workspace`:
# builds the module into the virtual environment pyenv under cargo's target folder
# ($CARGO_TARGET_DIR, default target/; created, with maturin, numpy and pytest from PyPI, when
# missing; python3-venv is installed when Python lacks venv) and runs its pytest suite, which
# compares with the `ivray` binary that cargo test built (TARGET/debug/ivray, or $IVRAY_BIN).
set -euo pipefail
cd "$(dirname "$0")/.."

start=$(date +%s)
target="${CARGO_TARGET_DIR:-$PWD/target}"
case "$target" in /*) ;; *) target="$PWD/$target" ;; esac
venv="$target/pyenv"
if [ ! -x "$venv/bin/python" ]; then
    if ! python3 -m venv "$venv" 2>/dev/null; then
        rm -rf "$venv"
        sudo=""
        if [ "$(id -u)" -ne 0 ]; then
            sudo="sudo"
        fi
        export DEBIAN_FRONTEND=noninteractive
        $sudo apt-get update
        $sudo apt-get install -y python3 python3-venv
        python3 -m venv "$venv"
    fi
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check "maturin>=1.9.4,<2" numpy pytest

# maturin builds with the dev profile. At the test profile's opt-level (1, in Cargo.toml) the
# dev profile compiles the same units as `cargo test`, so the core crates it compiled are
# reused from target/debug and only pyo3 and the binding crate are built.
(cd python && CARGO_PROFILE_DEV_OPT_LEVEL=1 VIRTUAL_ENV="$venv" PATH="$venv/bin:$PATH" \
    maturin develop --quiet)
built=$(date +%s)

if [ -z "${IVRAY_BIN:-}" ] && [ ! -x "$target/debug/ivray" ]; then
    cargo build -p ivray-cli
fi
IVRAY_BIN="${IVRAY_BIN:-$target/debug/ivray}" \
    "$venv/bin/python" -m pytest python/tests -q -p no:cacheprovider
echo "python module: built in $((built - start)) s, tested in $(($(date +%s) - built)) s"
