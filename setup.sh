#!/usr/bin/env bash
# FaceSketch setup: install the Debian packages, build the native core and the Python module,
# build the dataset and the statistical model from the open data, and print the model summary.
# Idempotent: re-running only rebuilds what changed.
#   ./setup.sh                 (as root, or with sudo available)
#   FACESKETCH_DATA=/path/to/data ./setup.sh
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"

PACKAGES=(cmake g++ make pkg-config libeigen3-dev libopenmesh-dev libopenimageio-dev
          openimageio-tools pybind11-dev libgtest-dev python3.11 python3.11-dev python3-numpy
          python3-scipy python3-pytest python3-matplotlib blender xvfb imagemagick
          fonts-dejavu-core xauth)

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "== installing Debian packages: ${missing[*]}"
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -o DPkg::Lock::Timeout=600 -qq
  $SUDO apt-get install -y -q -o DPkg::Lock::Timeout=600 "${missing[@]}"
fi

data="${FACESKETCH_DATA:-$(cd .. && pwd)/shared/data}"
if [ ! -f "$data/makehuman/base.obj" ]; then
  echo "setup.sh: the open data was not found at $data (expected makehuman/base.obj)." >&2
  echo "setup.sh: get it as README.md 'The open data' explains, then run FACESKETCH_DATA=/path/to/data ./setup.sh" >&2
  exit 2
fi

echo "== configuring and building (build/)"
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DPython_EXECUTABLE=/usr/bin/python3.11 \
  -DFACESKETCH_DATA="$data" >/dev/null
cmake --build build -j "$(nproc)"

echo "== building the dataset and the statistical model (build/model)"
tools/facesketch build-model --data "$data" --out build/model

echo "== the bundled example: sketch -> textured face and two cartoon variants (build/demo)"
tools/demo.sh
