# Shell helpers shared by the tools/ scripts (sourced, not run).

# build_coin_tool NAME HEADER LIB...: compiles tools/NAME/NAME.cpp against Coin3D into
# ${CARGO_TARGET_DIR:-target}/NAME/NAME (never committed) unless that binary is newer than its
# source and these scripts, and prints the binary's path. HEADER is the Coin header whose
# absence means libcoin-dev is missing; LIBs are the libraries to link (-lCoin ...).
build_coin_tool() {
  local name="$1" header="$2"
  shift 2
  local tools root out src bin
  tools="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
  root="$(cd "$tools/.." && pwd)"
  out="${CARGO_TARGET_DIR:-$root/target}/$name"
  mkdir -p "$out"
  if [ ! -f "/usr/include/Inventor/$header" ]; then
    echo "$name/build.sh: Coin3D headers missing: apt-get install -y libcoin-dev" >&2
    return 1
  fi
  src="$tools/$name/$name.cpp"
  bin="$out/$name"
  if [ -x "$bin" ] && [ "$bin" -nt "$src" ] && [ "$bin" -nt "$tools/$name/build.sh" ] &&
    [ "$bin" -nt "${BASH_SOURCE[0]}" ]; then
    echo "$bin"
    return 0
  fi
  g++ -std=c++14 -O2 -Wall -Wextra -Wno-unused-parameter "$src" -o "$bin.tmp" "$@"
  mv "$bin.tmp" "$bin"
  echo "$bin"
}

# with_display WHO CMD...: runs CMD under the X display there is, or under a virtual one
# (xvfb-run, GLX on). Coin tessellates NURBS surfaces through GLU, which needs a GL context:
# without a display it crashes on household/teapot.iv and scenes/glider.iv.
with_display() {
  local who="$1"
  shift
  if [ -n "${DISPLAY:-}" ]; then
    "$@"
  else
    if ! command -v xvfb-run >/dev/null; then
      echo "$who: no DISPLAY and no xvfb-run: apt-get install -y xvfb xauth" >&2
      return 1
    fi
    xvfb-run -a -s "-screen 0 640x480x24 +iglx" "$@"
  fi
}
