#!/usr/bin/env bash
# Renders every sample model (plus the .env variants and examples/*.iv) to OUTDIR/*.png and
# writes OUTDIR/index.html showing them all with their names, for looking at by eye, and
# OUTDIR/contact-sheet.png with all of them as 128² tiles (tools/contact_sheet.py).
#
#   tools/gallery.sh OUTDIR [SIZE]        SIZE defaults to 512 (a square SIZExSIZE image)
#
# Environment: IVRAY_MODELS (default /usr/share/inventor/data/models), IVRAY_GALLERY_ARGS
# (extra `ivray render` arguments for every image, e.g. "--spp 4").
# A model that fails to render gets a row in the page with its error instead of an image; the
# script itself exits 1 if any render failed, after rendering everything else.
set -uo pipefail

if [ $# -lt 1 ] || [ $# -gt 2 ]; then
  echo "usage: tools/gallery.sh OUTDIR [SIZE]" >&2
  exit 2
fi
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="$1"
size="${2:-512}"
case "$size" in
  ''|*[!0-9]*) echo "gallery: SIZE must be a number of pixels, found '$size'" >&2; exit 2 ;;
esac
models="${IVRAY_MODELS:-/usr/share/inventor/data/models}"
if [ ! -d "$models" ]; then
  echo "gallery: sample models not found at $models (apt-get install inventor-data)" >&2
  exit 1
fi
mkdir -p "$out"
out="$(cd "$out" && pwd)"

# Build once, then call the binary: `cargo run` per image would re-check the build 100 times.
(cd "$root" && cargo build --release -p ivray-cli) || exit 1
ivray="$root/target/release/ivray"
read -r -a extra <<<"${IVRAY_GALLERY_ARGS:-}"

# Each entry: NAME|SCENE|extra args separated by spaces. NAME becomes NAME.png.
entries=()
while IFS= read -r f; do
  rel="${f#"$models"/}"
  name="${rel%.iv}"
  name="${name//\//_}"
  args=""
  # chesschairs includes the board by an absolute IRIX path, found only by the fallback
  # search, which leaves the scene's folder.
  [ "$rel" = "scenes/chesschairs.iv" ] && args="--allow-outside-includes"
  entries+=("$name|$f|$args")
done < <(find "$models" -name '*.iv' | LC_ALL=C sort)
for env in chesschairs glider stagedancers; do
  args="-e $models/scenes/$env.env"
  [ "$env" = chesschairs ] && args="$args --allow-outside-includes"
  entries+=("scenes_${env}+env|$models/scenes/$env.iv|$args")
done
# An example may name the render arguments it is meant for in a `# ivray-args: ...` line.
for f in "$root"/examples/*.iv; do
  [ -e "$f" ] || continue
  name="examples_$(basename "${f%.iv}")"
  args=$(sed -n 's/^# ivray-args:[[:space:]]*//p' "$f" | head -1)
  entries+=("$name|$f|$args")
done

html="$out/index.html"
{
  echo '<!doctype html><html><head><meta charset="utf-8"><title>ivray gallery</title>'
  echo '<style>body{background:#333;color:#eee;font:14px sans-serif}'
  echo 'figure{display:inline-block;margin:6px;vertical-align:top}'
  echo "img{width:${size}px;max-width:45vw;border:1px solid #666}"
  echo 'figcaption{max-width:45vw;word-wrap:break-word} .err{color:#f88;white-space:pre-wrap}</style>'
  echo "</head><body><h1>ivray gallery (${size}&times;${size}, $(date -u +%Y-%m-%dT%H:%MZ))</h1>"
} >"$html"

failed=0
total=0
start=$(date +%s)
for e in "${entries[@]}"; do
  IFS='|' read -r name scene args <<<"$e"
  read -r -a a <<<"$args"
  total=$((total + 1))
  t0=$(date +%s.%N)
  if err=$("$ivray" render "$scene" -o "$out/$name.png" --size "${size}x${size}" -q "${a[@]}" "${extra[@]}" 2>&1 >/dev/null); then
    t1=$(date +%s.%N)
    secs=$(awk -v a="$t0" -v b="$t1" 'BEGIN{printf "%.2f", b-a}')
    printf '%-40s %6s s\n' "$name" "$secs"
    # Warnings (unsupported nodes, clamped indices...) are shown under the image.
    note=$(printf '%s' "$err" | sed 's/&/\&amp;/g; s/</\&lt;/g' | head -5)
    printf '<figure><a href="%s.png"><img src="%s.png" alt="%s"></a><figcaption><b>%s</b> (%s s)<br><small>%s</small></figcaption></figure>\n' \
      "$name" "$name" "$name" "$name" "$secs" "$note" >>"$html"
  else
    failed=$((failed + 1))
    printf '%-40s FAILED\n%s\n' "$name" "$err" >&2
    msg=$(printf '%s' "$err" | sed 's/&/\&amp;/g; s/</\&lt;/g' | head -20)
    printf '<figure><figcaption><b>%s</b><div class="err">%s</div></figcaption></figure>\n' \
      "$name" "$msg" >>"$html"
  fi
done
echo '</body></html>' >>"$html"
# One picture of them all for README (docs/gallery.png is made this way): 128² tiles, in the
# page's order, 10 to a row.
sheet=()
for e in "${entries[@]}"; do
  IFS='|' read -r name _ _ <<<"$e"
  sheet+=("$out/$name.png")
done
python3 "$root/tools/contact_sheet.py" "$out/contact-sheet.png" 128 10 "${sheet[@]}" ||
  echo "gallery: no contact sheet (python3 missing?)" >&2
echo "gallery: $total images ($failed failed) in $(($(date +%s) - start)) s: $html"
[ "$failed" -eq 0 ]
