#!/usr/bin/env bash
# Builds tools/coingl/coingl.cpp into target/coingl/coingl (never committed) and prints its path.
# Needs Debian's libcoin-dev and g++:  apt-get install -y libcoin-dev g++
# (running it needs an X display with GLX: xvfb xauth and Mesa's libgl1-mesa-dri).
set -euo pipefail
. "$(dirname "${BASH_SOURCE[0]}")/../lib.sh"
build_coin_tool coingl SoOffscreenRenderer.h -lCoin -lGL -lX11
