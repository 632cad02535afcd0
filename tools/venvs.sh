# Sourced by setup.sh: find interpreters and make the pinned venvs (bash functions).
# Venvs live in $FACESKETCH_VENVS (default ~/.cache/facesketch/venvs), one per requirements file
# tools/requirements/NAME.txt, named NAME-<first 12 hex of its sha256>: the same pins give the
# same venv on every clone; changed pins make a new one.

FACESKETCH_VENVS="${FACESKETCH_VENVS:-$HOME/.cache/facesketch/venvs}"
export FACESKETCH_VENVS

# fs_find_python 3.11: a CPython of that version with its headers (pyenv's, else Debian's).
fs_find_python() {
  local want="$1" c cands=()
  cands+=("$(command -v "python$want" 2>/dev/null || true)")
  if command -v pyenv >/dev/null 2>&1; then
    for c in "$(pyenv root)"/versions/"$want"*/bin/python"$want"; do cands+=("$c"); done
  fi
  for c in /root/.pyenv/versions/"$want"*/bin/python"$want" /usr/bin/python"$want" /usr/local/bin/python"$want"; do
    cands+=("$c")
  done
  for c in "${cands[@]}"; do
    [ -n "$c" ] && [ -x "$c" ] || continue
    if "$c" -c "import sys, sysconfig, os; v='$want'.split('.'); \
sys.exit(0 if sys.version_info[:2] == (int(v[0]), int(v[1])) and \
os.path.isfile(os.path.join(sysconfig.get_paths()['include'], 'Python.h')) else 1)" 2>/dev/null \
       && "$c" -m venv --help >/dev/null 2>&1; then
      echo "$c"
      return 0
    fi
  done
  return 1
}

# fs_venv NAME PYTHON: make or reuse the venv of tools/requirements/NAME.txt; prints its path.
fs_venv() {
  local name="$1" py="$2" req hash dir
  req="$(dirname "${BASH_SOURCE[0]}")/requirements/$name.txt"
  hash="$( (cat "$req"; "$py" -c 'import sys; print(sys.version)') | sha256sum | cut -c1-12)"
  dir="$FACESKETCH_VENVS/$name-$hash"
  if [ ! -f "$dir/.complete" ]; then
    echo "== venv $name ($dir)" >&2
    rm -rf "$dir"
    mkdir -p "$FACESKETCH_VENVS"
    "$py" -m venv "$dir" >&2
    "$dir/bin/python" -m pip install -q --disable-pip-version-check -r "$req" >&2
    touch "$dir/.complete"
  fi
  echo "$dir"
}

# fs_bpy_venvs PY311 [PY313]: the Blender-as-a-module venvs of the test matrix, listed in
# build/blender_matrix.txt ("name python" per line) for CMake.
fs_bpy_venvs() {
  local py311="$1" py313="${2:-}" list="build/blender_matrix.txt" v
  : > "$list.tmp"
  for v in bpy-4.2 bpy-4.5; do
    echo "$v $(fs_venv "$v" "$py311")/bin/python" >> "$list.tmp"
  done
  if [ -n "$py313" ]; then
    echo "bpy-5.3 $(fs_venv bpy-5.3 "$py313")/bin/python" >> "$list.tmp"
  else
    echo "setup.sh: no Python 3.13: the Blender 5.3 module (bpy-5.3) is not set up" >&2
  fi
  mv "$list.tmp" "$list"
}
