#!/usr/bin/env bash
# FaceSketch demo: the committed example sketch -> detected landmarks -> 3D face (+ cartoon
# variants) -> renders -> montage.
#
#   tools/demo.sh            (from anywhere; needs the built model in build/model and Blender)
#
# The landmarks are found in the sketch by the model's detector (tools/facesketch detect ->
# build/demo/detected_landmarks.json); a model built without the detector falls back to the
# committed data/example/sketch_landmarks.json (FACESKETCH_DEMO_LANDMARKS=file forces that).
# Writes build/demo/human/ (reconstruction), build/demo/human.png (render), and, when the
# command line has --cartoon, build/demo/cartoon_<name>/ and build/demo/cartoon_<name>.png for
# every data/cartoon/<name>/face.obj; then the montage build/demo/result.png (sketch | human |
# cartoons); with FACESKETCH_DEMO_UPDATE_DOCS=1 it is also copied to docs/demo.png.
# Environment: BLENDER (default /usr/bin/blender), FACESKETCH_DEMO_OUT (default build/demo),
# FACESKETCH_DEMO_SAMPLES (default 16).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(dirname "$here")"
cd "$repo"

blender="${BLENDER:-/usr/bin/blender}"
# Debian's Blender takes its Python home from the first python3 on PATH: put its own first.
export PATH="$(dirname "$(readlink -f "$blender" 2>/dev/null || echo "$blender")"):$PATH"
out="${FACESKETCH_DEMO_OUT:-build/demo}"
samples="${FACESKETCH_DEMO_SAMPLES:-16}"
example="data/example"
# held-out subject 0 (mh2_000) of build/model/dataset/subjects.json: see data/example/README.md
gender=female
ethnicity=european

for tool in montage convert; do
  command -v "$tool" >/dev/null || { echo "demo.sh: ImageMagick '$tool' not found" >&2; exit 2; }
done
[ -x "$blender" ] || { echo "demo.sh: Blender not found at $blender (set BLENDER)" >&2; exit 2; }
[ -f "$example/sketch_landmarks.json" ] || {
  echo "demo.sh: $example/sketch_landmarks.json missing (run tools/make_example.py)" >&2; exit 2; }

mkdir -p "$out"
out="$(realpath "$out")"

render() {  # render OBJ PNG
  "$blender" --background --factory-startup --python-exit-code 1 \
    --python tools/blender/render_face.py -- \
    --obj "$1" --out "$2" --size 512 --samples "$samples" --view three_quarter \
    > "$out/blender.log" 2>&1 || { cat "$out/blender.log" >&2; echo "demo.sh: render of $1 failed" >&2; exit 1; }
  grep '^render_face:' "$out/blender.log" || true
}

landmarks="$example/sketch_landmarks.json"
sketch_label="sketch"
if [ "${FACESKETCH_DEMO_LANDMARKS:-detect}" = detect ] &&
   tools/facesketch info --json | grep -q '"detector": {"trained": true'; then
  echo "demo.sh: detecting the landmarks in $example/sketch.png"
  tools/facesketch detect "$example/sketch.png" --out "$out/detected_landmarks.json"
  landmarks="$out/detected_landmarks.json"
  sketch_label="sketch + detected landmarks"
else
  echo "demo.sh: using the committed landmarks $landmarks (no detector in the model)"
fi

echo "demo.sh: reconstructing the human face"
tools/facesketch reconstruct "$landmarks" --out "$out/human" \
  --gender "$gender" --ethnicity "$ethnicity"
render "$out/human/face.obj" "$out/human.png"
panels=("$out/human.png")
labels=("reconstruction")

if tools/facesketch reconstruct --help 2>/dev/null | grep -q -- '--cartoon'; then
  shopt -s nullglob
  for cs in data/cartoon/*/face.obj; do
    name="$(basename "$(dirname "$cs")")"
    echo "demo.sh: cartoon variant '$name'"
    tools/facesketch reconstruct "$landmarks" --out "$out/cartoon_$name" \
      --gender "$gender" --ethnicity "$ethnicity" \
      --cartoon "$cs" --cartoon-mode blend --cartoon-weight 0.6 --cartoon-color hsv
    render "$out/cartoon_$name/face.obj" "$out/cartoon_$name.png"
    panels+=("$out/cartoon_$name.png")
    labels+=("cartoon: $name")
  done
  shopt -u nullglob
else
  echo "demo.sh: this build has no --cartoon yet; skipping the cartoon variants"
fi

# sketch panel: the 1024 px line drawing at 512 px, as RGB so the montage is uniform
# (with the landmarks it was reconstructed from drawn as red dots when they were detected)
dots=()
if [ "$landmarks" != "$example/sketch_landmarks.json" ]; then
  draw="$(/usr/bin/python3.11 -c '
import json, sys
d = json.load(open(sys.argv[1])); s = 512.0 / d["image"]["width"]
print(" ".join(f"circle {x * s:.1f},{y * s:.1f} {x * s + 2.2:.1f},{y * s:.1f}" for x, y in d["points"]))
' "$landmarks")"
  dots=(-fill '#d73027' -stroke none -draw "$draw")
fi
convert "$example/sketch.png" -colorspace sRGB -type TrueColor -resize 512x512 "${dots[@]}" \
  "$out/sketch_512.png"
font=/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf
fontarg=()
if [ -f "$font" ]; then fontarg=(-font "$font"); fi
args=(-pointsize 22 "${fontarg[@]}" -label "$sketch_label" "$out/sketch_512.png")
for i in "${!panels[@]}"; do
  args+=(-label "${labels[$i]}" "${panels[$i]}")
done
montage "${args[@]}" -tile "$(( ${#panels[@]} + 1 ))x1" -geometry 512x512+6+6 \
  -background white "$out/result_full.png"
# docs/demo.png stays small: at most 1400 px wide, 8-bit palette PNG if that is smaller
convert "$out/result_full.png" -resize '1400x>' -strip "$out/result.png"
convert "$out/result.png" -colors 256 -strip "PNG8:$out/result_pal.png"
if [ "$(stat -c %s "$out/result_pal.png")" -lt "$(stat -c %s "$out/result.png")" ] &&
   [ "$(stat -c %s "$out/result.png")" -gt 500000 ]; then
  mv "$out/result_pal.png" "$out/result.png"
else
  rm -f "$out/result_pal.png"
fi
rm -f "$out/result_full.png" "$out/blender.log"
# The README's picture is refreshed only on request (a demo run leaves the checkout clean).
if [ "${FACESKETCH_DEMO_UPDATE_DOCS:-0}" = 1 ]; then
  mkdir -p docs
  cp "$out/result.png" docs/demo.png
  size=$(stat -c %s docs/demo.png)
  [ "$size" -le 500000 ] || echo "demo.sh: warning: docs/demo.png is $size bytes (> 500 KB)" >&2
fi

echo "demo.sh: outputs"
[ "$landmarks" = "$example/sketch_landmarks.json" ] || echo "  $landmarks"
echo "  $out/human/ (face.obj, face.mtl, face_texture.png, landmarks3d.json, report.json)"
for p in "${panels[@]}"; do echo "  $p"; done
for d in "$out"/cartoon_*/; do if [ -d "$d" ]; then echo "  ${d%/}"; fi; done
echo "  $out/result.png"
[ "${FACESKETCH_DEMO_UPDATE_DOCS:-0}" = 1 ] && echo "  $repo/docs/demo.png" || true
