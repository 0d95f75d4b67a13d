# Shell helpers shared by the whole-frame peer comparisons (pov_compare.sh, raytrace_compare.sh);
# sourced, not run. They read the caller's ROOT, OUT, IVRAY and the arrays `names` and `cmds`
# (one command line a name).

# Checks POV-Ray is there and builds ivray's release binary (unless NO_BUILD=1).
need_povray_and_ivray() {
  command -v povray >/dev/null || { echo "povray is not installed (apt-get install povray)" >&2; exit 1; }
  if [ "${NO_BUILD:-0}" != 1 ]; then
    (cd "$ROOT" && cargo build --release -p ivray-cli >&2)
  fi
  [ -x "$IVRAY" ] || { echo "$IVRAY missing: cargo build --release -p ivray-cli" >&2; exit 1; }
}

# The commit the figures are for, and whether the render code has uncommitted changes.
ivray_commit() {
  local commit
  if commit=$(git -C "$ROOT" rev-parse --short HEAD 2>/dev/null); then
    git -C "$ROOT" diff --quiet HEAD -- crates || commit="$commit + uncommitted changes in crates/"
  else
    commit=$(cat "$ROOT/SNAP_COMMIT" 2>/dev/null || echo '?') # an exported snapshot (git archive)
  fi
  echo "$commit"
}

# timed_rounds FIRST LAST: rounds FIRST..LAST, each timing every command of `cmds` once, in
# order, into $OUT/round_R.json (hyperfine's JSON; GNU time's figures in the same shape when
# hyperfine is missing). Interleaving lets every command see the same mix of the machine's load.
timed_rounds() {
  local r i e u s
  rm -f "$OUT"/round_*.json
  for ((r = $1; r <= $2; r++)); do
    if command -v hyperfine >/dev/null; then
      local args=()
      for i in "${!names[@]}"; do args+=(-n "${names[$i]}" "${cmds[$i]}"); done
      hyperfine -N --runs 1 --style none --export-json "$OUT/round_$r.json" "${args[@]}" >/dev/null
    else
      echo '{"results": [' >"$OUT/round_$r.json"
      for i in "${!names[@]}"; do
        # shellcheck disable=SC2086 # the command lines are meant to be split into words
        /usr/bin/time -f "%e %U %S" -o "$OUT/time.txt" ${cmds[$i]} >/dev/null 2>&1
        read -r e u s <"$OUT/time.txt"
        [ "$i" -gt 0 ] && echo , >>"$OUT/round_$r.json"
        echo "{\"command\": \"${names[$i]}\", \"times\": [$e], \"user\": $u, \"system\": $s}" >>"$OUT/round_$r.json"
      done
      echo ']}' >>"$OUT/round_$r.json"
    fi
    echo "round $r of $2 done" >&2
  done
  echo "# load $(cut -d' ' -f1-3 /proc/loadavg) at the end of the timed rounds"
}
