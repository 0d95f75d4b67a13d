#!/usr/bin/env bash
# Builds tools/coinpick/coinpick.cpp into target/coinpick/coinpick (never committed).
# Needs Debian's libcoin-dev and g++:  apt-get install -y libcoin-dev g++
set -euo pipefail
. "$(dirname "${BASH_SOURCE[0]}")/../lib.sh"
build_coin_tool coinpick SoDB.h -lCoin
