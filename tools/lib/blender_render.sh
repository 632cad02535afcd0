# Shared setup of the scripts that render with Blender and put the pictures together with
# ImageMagick (tools/demo.sh, tools/make_cartoon_sheet.sh). Source it, do not run it:
#
#   source "$(dirname "${BASH_SOURCE[0]}")/lib/blender_render.sh"
#
# It changes to the repository, sets `repo`, `script` (the caller's name, for messages),
# `blender` (BLENDER, default /usr/bin/blender) with Blender's own directory first on PATH, and
# `fontarg` (ImageMagick's -font DejaVuSans when installed); it exits 2 when ImageMagick or
# Blender is missing. `render OBJ PNG` renders with tools/blender/render_face.py at
# $render_size px, $render_samples samples and view $render_view, logging to $out/blender.log
# (the caller sets these and `out`).
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
script="$(basename "$0")"
cd "$repo"

blender="${BLENDER:-/usr/bin/blender}"
# Debian's Blender takes its Python home from the first python3 on PATH: put its own first.
export PATH="$(dirname "$(readlink -f "$blender" 2>/dev/null || echo "$blender")"):$PATH"

for tool in montage convert; do
  command -v "$tool" >/dev/null || { echo "$script: ImageMagick '$tool' not found" >&2; exit 2; }
done
[ -x "$blender" ] || { echo "$script: Blender not found at $blender (set BLENDER)" >&2; exit 2; }

font=/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf
fontarg=()
if [ -f "$font" ]; then fontarg=(-font "$font"); fi

render() {  # render OBJ PNG
  "$blender" --background --factory-startup --python-exit-code 1 \
    --python tools/blender/render_face.py -- \
    --obj "$1" --out "$2" --size "$render_size" --samples "$render_samples" \
    --view "$render_view" \
    > "$out/blender.log" 2>&1 || {
      cat "$out/blender.log" >&2; echo "$script: render of $1 failed" >&2; exit 1; }
  grep '^render_face:' "$out/blender.log" || true
}
