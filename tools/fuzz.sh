#!/usr/bin/env bash
# Fuzz the native core with libFuzzer (clang++, AddressSanitizer + UndefinedBehaviorSanitizer,
# Eigen's index assertions on): configures a clang build in build/fuzz, builds the targets of
# native/fuzz/, replays each seed corpus (native/fuzz/corpus/<target>/), then fuzzes each target
# for SECONDS (default 60). Fails on any crash, sanitizer report, timeout or out-of-memory; the
# input that did it is kept in build/fuzz/artifacts/<target>/ (add it to the seed corpus and make
# it a GoogleTest regression). Inputs found while fuzzing accumulate in build/fuzz/corpus/.
# Then the Python readers of user files, with atheris (tools/fuzz_python.py, seeds in
# tools/fuzz_corpus/; FACESKETCH_PYFUZZ_TARGETS=none skips them).
#
#   tools/fuzz.sh [SECONDS]        SECONDS = 0: build and replay the corpora only
#   tools/fuzz.sh --update-corpus  rewrite the seed corpora with make_fuzz_corpus
#
# Needs Debian's clang and libclang-rt-14-dev (libFuzzer). FACESKETCH_FUZZ_BUILD overrides the
# build directory.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
root=$PWD
build=${FACESKETCH_FUZZ_BUILD:-$root/build/fuzz}
# shellcheck disable=SC2206
targets=(${FACESKETCH_FUZZ_TARGETS:-fuzz_model_loader fuzz_png_unfilter fuzz_detector_image})
update=0
seconds=60
case "${1:-}" in
  --update-corpus) update=1 ;;
  "") ;;
  *[!0-9]*) echo "usage: tools/fuzz.sh [SECONDS] | --update-corpus" >&2; exit 2 ;;
  *) seconds=$1 ;;
esac
if ! command -v clang++ >/dev/null; then
  echo "tools/fuzz.sh: clang++ is missing (apt-get install clang libclang-rt-14-dev)" >&2
  exit 2
fi

start=$SECONDS
mkdir -p "$build"
cmake -S "$root" -B "$build" -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DFACESKETCH_FUZZ=ON -DFACESKETCH_BUILD_TESTS=OFF -DFACESKETCH_BUILD_PYTHON=OFF \
  -DFACESKETCH_WITH_IMAGEIO=OFF >"$build/configure.log" 2>&1 ||
  { cat "$build/configure.log"; exit 1; }
cmake --build "$build" -j "$(nproc)" --target "${targets[@]}"
echo "fuzz: built in $((SECONDS - start)) s"

if [ "$update" = 1 ]; then
  cmake --build "$build" -j "$(nproc)" --target make_fuzz_corpus
  rm -rf "$root/native/fuzz/corpus"
  "$build/native/fuzz/make_fuzz_corpus" "$root/native/fuzz/corpus"
  echo "fuzz: seed corpora rewritten in native/fuzz/corpus/"
  exit 0
fi

export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:allocator_may_return_null=0}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
status=0

# fuzz_one LABEL SEEDS FINDING CMD...: replay the seed corpus SEEDS, then fuzz for $seconds with
# build/fuzz/corpus/LABEL as the working corpus; CMD is the libFuzzer binary (or atheris script)
# and FINDING what the summary line calls a clean run. Sets status=1 on any failure.
fuzz_one() {
  local label=$1 seeds=$2 finding=$3 t0 runs
  shift 3
  if [ ! -d "$seeds" ] || [ -z "$(ls -A "$seeds")" ]; then
    echo "fuzz: $label: no seed corpus in $seeds"
    status=1
    return
  fi
  mkdir -p "$build/corpus/$label" "$build/artifacts/$label"
  t0=$SECONDS
  if ! "$@" -runs=0 -timeout=30 -artifact_prefix="$build/artifacts/$label/" "$seeds" \
      >"$build/$label.replay.log" 2>&1; then
    grep -v '^#\|^INFO' "$build/$label.replay.log" | tail -n 40
    echo "fuzz: $label: FAILED replaying $seeds (log: $build/$label.replay.log)"
    status=1
    return
  fi
  echo "fuzz: $label: replayed $(ls "$seeds" | wc -l) seeds in $((SECONDS - t0)) s"
  [ "$seconds" = 0 ] && return
  t0=$SECONDS
  if ! "$@" -max_total_time="$seconds" -timeout=30 -rss_limit_mb=2048 -print_final_stats=1 \
      -artifact_prefix="$build/artifacts/$label/" "$build/corpus/$label" "$seeds" \
      >"$build/$label.fuzz.log" 2>&1; then
    grep -v '^#\|^INFO' "$build/$label.fuzz.log" | tail -n 60
    echo "fuzz: $label: FAILED (artifacts: $build/artifacts/$label/, log: $build/$label.fuzz.log)"
    status=1
    return
  fi
  runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$build/$label.fuzz.log")
  echo "fuzz: $label: ${runs:-?} inputs in $((SECONDS - t0)) s, $finding" \
       "(corpus $(ls "$build/corpus/$label" | wc -l) + $(ls "$seeds" | wc -l) seeds)"
}

for t in "${targets[@]}"; do
  fuzz_one "$t" "$root/native/fuzz/corpus/$t" "no crash" "$build/native/fuzz/$t"
done

# The Python readers of user files (landmark JSON, CS-face OBJ/MTL, PNG, bundle manifest), with
# atheris from the dev venv: tools/fuzz_python.py (seeds in tools/fuzz_corpus/). Same rules.
py=${FACESKETCH_PYTHON:-$root/build/venv/bin/python}
# shellcheck disable=SC2206
pytargets=(${FACESKETCH_PYFUZZ_TARGETS:-landmark_file cs_face png bundle_manifest})
[ "${pytargets[*]}" = none ] && pytargets=()
export PYTHONPATH="$root/build/python${PYTHONPATH:+:$PYTHONPATH}"
if ! "$py" -c "import atheris, facesketch._core" 2>/dev/null; then
  echo "fuzz: $py lacks atheris or facesketch._core (run ./setup.sh): Python targets not run"
  status=1
  pytargets=()
fi
for t in "${pytargets[@]}"; do
  fuzz_one "py_$t" "$root/tools/fuzz_corpus/$t" "no uncaught exception" \
    "$py" "$root/tools/fuzz_python.py" "$t"
done
echo "fuzz: total $((SECONDS - start)) s"
exit $status
