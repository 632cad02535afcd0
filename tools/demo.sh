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
# When reconstruct has --output head: build/demo/head/ (the head output) and the head avatar's
# Cycles renders (tools/blender/render_head.py: front, 3/4, the smile, blink and jawOpen
# expressions from expressions.npz) plus the cartoon heads (build/demo/head_cartoon_<name>/, at
# most two), combined into build/demo/head.png (docs/head.png with FACESKETCH_DEMO_UPDATE_DOCS=1;
# FACESKETCH_DEMO_HEAD=0 skips it; _HEAD_SIZE default 384 px, _HEAD_SAMPLES default 24).
# Environment: BLENDER (default /usr/bin/blender), FACESKETCH_DEMO_OUT (default build/demo),
# FACESKETCH_DEMO_SAMPLES (default 16), FACESKETCH_DEMO_CARTOONS (default "goblin toon").
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/lib/blender_render.sh"  # cd repo, blender, render, fontarg

out="${FACESKETCH_DEMO_OUT:-build/demo}"
samples="${FACESKETCH_DEMO_SAMPLES:-16}"
render_size=512 render_samples="$samples" render_view=three_quarter
# the cartoon styles shown (all six bundled ones are in docs/cartoon_styles.png)
cartoons="${FACESKETCH_DEMO_CARTOONS:-goblin toon}"
example="data/example"
# held-out subject 0 (mh2_000) of build/model/dataset/subjects.json: see data/example/README.md
gender=female
ethnicity=european

[ -f "$example/sketch_landmarks.json" ] || {
  echo "demo.sh: $example/sketch_landmarks.json missing (run tools/make_example.py)" >&2; exit 2; }

mkdir -p "$out"
out="$(realpath "$out")"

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
  for name in $cartoons; do
    cs="data/cartoon/$name/face.obj"
    echo "demo.sh: cartoon variant '$name'"
    tools/facesketch reconstruct "$landmarks" --out "$out/cartoon_$name" \
      --gender "$gender" --ethnicity "$ethnicity" \
      --cartoon "$cs" --cartoon-mode blend --cartoon-weight 0.6 --cartoon-color hsv
    render "$out/cartoon_$name/face.obj" "$out/cartoon_$name.png"
    panels+=("$out/cartoon_$name.png")
    labels+=("cartoon: $name")
  done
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

# ---- the head avatar (--output head): head + eyes, brows, lashes, teeth, tongue, 3 expressions
# and the cartoon heads, in one picture build/demo/head.png (docs/head.png on request)
head_png=""
if [ "${FACESKETCH_DEMO_HEAD:-1}" = 1 ] &&
   tools/facesketch reconstruct --help 2>/dev/null | grep -q -- '--output'; then
  head_size="${FACESKETCH_DEMO_HEAD_SIZE:-384}"
  head_samples="${FACESKETCH_DEMO_HEAD_SAMPLES:-24}"
  render_head() {  # DIR PREFIX VIEWS
    "$blender" --background --factory-startup --python-exit-code 1 \
      --python tools/blender/render_head.py -- \
      --dir "$1" --out "$2" --views "$3" --size "$head_size" --samples "$head_samples" \
      > "$out/blender_head.log" 2>&1 || {
        cat "$out/blender_head.log" >&2; echo "demo.sh: head render of $1 failed" >&2; exit 1; }
    grep '^render_head:' "$out/blender_head.log" || true
  }
  echo "demo.sh: reconstructing the head (--output head)"
  tools/facesketch reconstruct "$landmarks" --out "$out/head" --output head \
    --gender "$gender" --ethnicity "$ethnicity"
  render_head "$out/head" "$out/head" front,three_quarter,smile,blink,jawOpen
  hpanels=("$out/sketch_head.png" "$out/head_front.png" "$out/head_three_quarter.png")
  hlabels=("$sketch_label" "head, front" "head, 3/4")
  epanels=("$out/head_smile.png" "$out/head_blink.png" "$out/head_jawOpen.png")
  elabels=("smile" "blink" "jaw open")
  convert "$out/sketch_512.png" -resize "${head_size}x${head_size}" "$out/sketch_head.png"
  if tools/facesketch reconstruct --help 2>/dev/null | grep -q -- '--cartoon'; then
    # one cartoon head per row (the goblin's and the toon's, or what data/cartoon holds)
    k=0
    for name in $cartoons; do
      [ "$k" -lt 2 ] || break
      cs="data/cartoon/$name/face.obj"
      echo "demo.sh: cartoon head '$name'"
      tools/facesketch reconstruct "$landmarks" --out "$out/head_cartoon_$name" --output head \
        --gender "$gender" --ethnicity "$ethnicity" \
        --cartoon "$cs" --cartoon-mode blend --cartoon-weight 0.6 --cartoon-color hsv
      render_head "$out/head_cartoon_$name" "$out/head_cartoon_$name" three_quarter
      if [ "$k" = 0 ]; then
        hpanels+=("$out/head_cartoon_${name}_three_quarter.png"); hlabels+=("cartoon head: $name")
      else
        epanels+=("$out/head_cartoon_${name}_three_quarter.png"); elabels+=("cartoon head: $name")
      fi
      k=$((k + 1))
    done
  fi
  args=(-pointsize 20 "${fontarg[@]}")
  for i in "${!hpanels[@]}"; do args+=(-label "${hlabels[$i]}" "${hpanels[$i]}"); done
  # the second row: the expressions (and the second cartoon head)
  for i in "${!epanels[@]}"; do args+=(-label "${elabels[$i]}" "${epanels[$i]}"); done
  cols=$(( ${#hpanels[@]} > ${#epanels[@]} ? ${#hpanels[@]} : ${#epanels[@]} ))
  montage "${args[@]}" -tile "${cols}x2" -geometry "${head_size}x${head_size}+6+6" \
    -background white "$out/head_full.png"
  convert "$out/head_full.png" -resize '1400x>' -strip "$out/head.png"
  convert "$out/head.png" -colors 256 -strip "PNG8:$out/head_pal.png"
  if [ "$(stat -c %s "$out/head_pal.png")" -lt "$(stat -c %s "$out/head.png")" ] &&
     [ "$(stat -c %s "$out/head.png")" -gt 500000 ]; then
    mv "$out/head_pal.png" "$out/head.png"
  else
    rm -f "$out/head_pal.png"
  fi
  rm -f "$out/head_full.png" "$out/sketch_head.png" "$out/blender_head.log"
  head_png="$out/head.png"
  if [ "${FACESKETCH_DEMO_UPDATE_DOCS:-0}" = 1 ]; then
    cp "$out/head.png" docs/head.png
    size=$(stat -c %s docs/head.png)
    [ "$size" -le 500000 ] || echo "demo.sh: warning: docs/head.png is $size bytes (> 500 KB)" >&2
  fi
else
  echo "demo.sh: no head output (--output head) in this build, or FACESKETCH_DEMO_HEAD=0: no head.png"
fi

echo "demo.sh: outputs"
[ "$landmarks" = "$example/sketch_landmarks.json" ] || echo "  $landmarks"
echo "  $out/human/ (face.obj, face.mtl, face_texture.png, landmarks3d.json, report.json)"
for p in "${panels[@]}"; do echo "  $p"; done
for d in "$out"/cartoon_*/; do if [ -d "$d" ]; then echo "  ${d%/}"; fi; done
echo "  $out/result.png"
[ "${FACESKETCH_DEMO_UPDATE_DOCS:-0}" = 1 ] && echo "  $repo/docs/demo.png" || true
if [ -n "$head_png" ]; then
  echo "  $out/head/ (head.obj + head_texture.png, parts/, expressions.npz, face.obj, report.json)"
  echo "  $head_png"
  [ "${FACESKETCH_DEMO_UPDATE_DOCS:-0}" = 1 ] && echo "  $repo/docs/head.png" || true
fi
