#!/usr/bin/env bash
# The style contact sheet docs/cartoon_styles.png (issue 17): top row, every bundled CS-face
# data/cartoon/<name>/face.obj rendered on its own; bottom row, the example reconstruction
# (data/example/sketch_landmarks.json) blended with it, --cartoon-mode blend --cartoon-weight 0.5
# (HSV colour); the first column is the human reconstruction itself. Cycles renders by
# tools/blender/render_face.py, put together with ImageMagick's montage.
#
#   tools/make_cartoon_sheet.sh         (from anywhere; needs build/model, Blender, ImageMagick)
#
# Environment: BLENDER (default /usr/bin/blender), FACESKETCH_SHEET_OUT (work folder, default
# build/cartoon_sheet), FACESKETCH_SHEET_SIZE (px per picture, default 320),
# FACESKETCH_SHEET_SAMPLES (default 16), FACESKETCH_SHEET_VIEW (front|three_quarter, default
# three_quarter), FACESKETCH_SHEET_DOCS (default docs/cartoon_styles.png).
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/lib/blender_render.sh"  # cd repo, blender, render, fontarg

out="${FACESKETCH_SHEET_OUT:-build/cartoon_sheet}"
size="${FACESKETCH_SHEET_SIZE:-320}"
render_size="$size"
render_samples="${FACESKETCH_SHEET_SAMPLES:-16}"
render_view="${FACESKETCH_SHEET_VIEW:-three_quarter}"
docs="${FACESKETCH_SHEET_DOCS:-docs/cartoon_styles.png}"
landmarks=data/example/sketch_landmarks.json
mkdir -p "$out"

tools/facesketch reconstruct "$landmarks" --out "$out/human" --gender female --ethnicity european
render "$out/human/face.obj" "$out/human.png"
top=(-label "CS-face:" "$out/human_blank.png")
bottom=(-label "example, weight 0" "$out/human.png")
convert -size "${size}x${size}" xc:white "$out/human_blank.png"
n=0
for cs in data/cartoon/*/face.obj; do
  name="$(basename "$(dirname "$cs")")"
  echo "make_cartoon_sheet.sh: $name"
  render "$cs" "$out/cs_$name.png"
  tools/facesketch reconstruct "$landmarks" --out "$out/blend_$name" --gender female \
    --ethnicity european --cartoon "$cs" --cartoon-mode blend --cartoon-weight 0.5 \
    --cartoon-color hsv
  render "$out/blend_$name/face.obj" "$out/blend_$name.png"
  top+=(-label "$name" "$out/cs_$name.png")
  bottom+=(-label "example + $name, 0.5" "$out/blend_$name.png")
  n=$((n + 1))
done
montage -pointsize 18 "${fontarg[@]}" "${top[@]}" "${bottom[@]}" -tile "$((n + 1))x2" \
  -geometry "${size}x${size}+4+4" -background white "$out/sheet.png"
mkdir -p "$(dirname "$docs")"
convert "$out/sheet.png" -resize '1800x>' -strip "$docs"
rm -f "$out/blender.log"
echo "make_cartoon_sheet.sh: wrote $docs"
