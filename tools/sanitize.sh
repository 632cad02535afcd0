#!/usr/bin/env bash
# The GoogleTest suite under AddressSanitizer + UndefinedBehaviorSanitizer (-fsanitize=address,
# undefined,float-cast-overflow, -fno-sanitize-recover=all: the first report fails the run),
# with Eigen's index assertions on (-O1 -g, no NDEBUG). Builds in build/asan (or
# $FACESKETCH_ASAN_BUILD) with the default C++ compiler (CXX=clang++ for clang) and runs
# facesketch_tests once, in one process. ModelValidation.TheBuiltModelIsValid checks
# build/model/model.fsm when setup.sh has built it (FACESKETCH_MODEL overrides).
#   tools/sanitize.sh [GTEST_FILTER]
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
root=$PWD
build=${FACESKETCH_ASAN_BUILD:-$root/build/asan}
san="-fsanitize=address,undefined,float-cast-overflow -fno-sanitize-recover=all"
start=$SECONDS
mkdir -p "$build"
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g" \
  -DCMAKE_CXX_FLAGS="$san -fno-omit-frame-pointer" \
  -DCMAKE_EXE_LINKER_FLAGS="$san" -DCMAKE_SHARED_LINKER_FLAGS="$san" \
  -DFACESKETCH_BUILD_PYTHON=OFF -DFACESKETCH_BUILD_TESTS=ON >"$build/configure.log" 2>&1 ||
  { cat "$build/configure.log"; exit 1; }
cmake --build "$build" -j "$(nproc)" --target facesketch_tests
echo "sanitize: built in $((SECONDS - start)) s"
if [ -z "${FACESKETCH_MODEL:-}" ] && [ -f "$root/build/model/model.fsm" ]; then
  export FACESKETCH_MODEL=$root/build/model
fi
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:strict_string_checks=1:detect_stack_use_after_return=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
t0=$SECONDS
"$build/native/tests/facesketch_tests" ${1:+--gtest_filter="$1"}
echo "sanitize: tests ran in $((SECONDS - t0)) s, no sanitizer report (total $((SECONDS - start)) s)"
