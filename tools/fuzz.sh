#!/usr/bin/env bash
# Fuzz the native core with libFuzzer (clang++, AddressSanitizer + UndefinedBehaviorSanitizer,
# Eigen's index assertions on): configures a clang build in build/fuzz, builds the targets of
# native/fuzz/, replays each seed corpus (native/fuzz/corpus/<target>/), then fuzzes each target
# for SECONDS (default 60). Fails on any crash, sanitizer report, timeout or out-of-memory; the
# input that did it is kept in build/fuzz/artifacts/<target>/ (add it to the seed corpus and make
# it a GoogleTest regression). Inputs found while fuzzing accumulate in build/fuzz/corpus/.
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
for t in "${targets[@]}"; do
  bin=$build/native/fuzz/$t
  seeds=$root/native/fuzz/corpus/$t
  if [ ! -d "$seeds" ] || [ -z "$(ls -A "$seeds")" ]; then
    echo "fuzz: $t: no seed corpus in $seeds (tools/fuzz.sh --update-corpus writes it)"
    status=1
    continue
  fi
  mkdir -p "$build/corpus/$t" "$build/artifacts/$t"
  t0=$SECONDS
  if ! "$bin" -runs=0 -timeout=30 -artifact_prefix="$build/artifacts/$t/" "$seeds" \
      >"$build/$t.replay.log" 2>&1; then
    tail -n 40 "$build/$t.replay.log"
    echo "fuzz: $t: FAILED replaying $seeds (log: $build/$t.replay.log)"
    status=1
    continue
  fi
  echo "fuzz: $t: replayed $(ls "$seeds" | wc -l) seeds in $((SECONDS - t0)) s"
  [ "$seconds" = 0 ] && continue
  t0=$SECONDS
  if ! "$bin" -max_total_time="$seconds" -timeout=30 -rss_limit_mb=2048 -print_final_stats=1 \
      -artifact_prefix="$build/artifacts/$t/" "$build/corpus/$t" "$seeds" \
      >"$build/$t.fuzz.log" 2>&1; then
    tail -n 60 "$build/$t.fuzz.log"
    echo "fuzz: $t: FAILED (artifacts: $build/artifacts/$t/, log: $build/$t.fuzz.log)"
    status=1
    continue
  fi
  runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$build/$t.fuzz.log")
  echo "fuzz: $t: ${runs:-?} inputs in $((SECONDS - t0)) s, no crash" \
       "(corpus $(ls "$build/corpus/$t" | wc -l) + $(ls "$seeds" | wc -l) seeds)"
done
echo "fuzz: total $((SECONDS - start)) s"
exit $status
