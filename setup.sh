#!/usr/bin/env bash
# FaceSketch setup: install the Debian packages and the pinned Python venvs, build the native
# core, the Python modules (one _core per Python ABI) and the Blender extension, build the model
# from the open data, and run the bundled example. Idempotent: re-running only redoes what changed.
#   ./setup.sh                 (as root, or with sudo available)
#   FACESKETCH_DATA=/path/to/data ./setup.sh
#   FACESKETCH_SKIP_DEMO=1 ./setup.sh      (no example renders)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"
repo="$(pwd)"

# ---- Debian packages (Debian 12 and 13). Python comes from the venvs below, not from apt.
PACKAGES=(cmake g++ make pkg-config libeigen3-dev libopenimageio-dev openimageio-tools
          libgtest-dev blender xvfb xauth imagemagick fonts-dejavu-core zlib1g-dev clang
          python3-numpy)  # numpy for the scripts Debian's Blender runs (its Python is Debian's)
# Debian 13 has no pyenv Python 3.13 of its own for the Blender 5.x wheel: use Debian's.
if [ -r /etc/debian_version ] && [ "$(cut -d. -f1 /etc/debian_version)" -ge 13 ] 2>/dev/null; then
  PACKAGES+=(python3.13-dev python3.13-venv)
fi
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

# libFuzzer and the sanitizer runtimes of Debian's default clang (tools/fuzz.sh, tools/sanitize.sh).
clang_major="$(clang --version | sed -n 's/.*clang version \([0-9]*\).*/\1/p' | head -1)"
if [ -n "$clang_major" ] && ! dpkg-query -W -f='${Status}' "libclang-rt-$clang_major-dev" 2>/dev/null | grep -q "install ok installed"; then
  echo "== installing libclang-rt-$clang_major-dev"
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get install -y -q -o DPkg::Lock::Timeout=600 "libclang-rt-$clang_major-dev" ||
    { $SUDO apt-get update -o DPkg::Lock::Timeout=600 -qq &&
      $SUDO apt-get install -y -q -o DPkg::Lock::Timeout=600 "libclang-rt-$clang_major-dev"; }
fi

data="${FACESKETCH_DATA:-$(cd .. && pwd)/shared/data}"
if [ ! -f "$data/makehuman/base.obj" ]; then
  echo "setup.sh: the open data was not found at $data (expected makehuman/base.obj)." >&2
  echo "setup.sh: get it as README.md 'The open data' explains, then run FACESKETCH_DATA=/path/to/data ./setup.sh" >&2
  exit 2
fi

# ---- Python venvs, pinned (tools/requirements/*.txt), kept outside the checkout and keyed by
# the hash of their requirements file, so a fresh clone reuses them and pip's cache keeps the
# large bpy wheels.
source tools/venvs.sh
py311="$(fs_find_python 3.11)" || { echo "setup.sh: no Python 3.11 found (pyenv or Debian)" >&2; exit 2; }
dev="$(fs_venv dev "$py311")"
mkdir -p build && ln -sfn "$dev" build/venv
extra=()
if py313="$(fs_find_python 3.13)"; then
  extra=("-DFACESKETCH_EXTRA_PYTHONS=$py313")
else
  py313=""
  echo "setup.sh: no Python 3.13 with headers: no cp313 wheel (Blender 5.1+) is built" >&2
fi
echo "== Blender as a Python module for the test matrix (tools/requirements/bpy-*.txt)"
fs_bpy_venvs "$py311" "$py313"

echo "== configuring and building (build/)"
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DFACESKETCH_PYTHON="$dev/bin/python" \
  "${extra[@]}" -DFACESKETCH_DATA="$data" >/dev/null
cmake --build build -j "$(nproc)"

echo "== building the dataset and the statistical model (build/model, bundle in build/model/bundle)"
tools/facesketch build-model --data "$data" --out build/model

echo "== the Blender extension (build/facesketch-extension.zip)"
tools/facesketch package-addon --out build/facesketch-extension.zip

if [ "${FACESKETCH_SKIP_DEMO:-0}" != "1" ]; then
  echo "== the bundled example: sketch -> textured face and two cartoon variants (build/demo)"
  tools/demo.sh
fi
