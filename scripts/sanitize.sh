#!/usr/bin/env bash
# Sanitizer and fuzzing builds (docs/testing.md). Not part of CI (.ci/run stays the GCC
# Release build of scripts/run-tests.sh). clang-14, -O1, assertions on, benchmarks off:
#   scripts/sanitize.sh asan [ctest-args...]  build/asan: ASan+UBSan, the whole CTest suite (the
#                                             fuzz targets' seed replays and bounded runs too)
#   scripts/sanitize.sh tsan [ctest-args...]  build/tsan: TSan, the whole CTest suite
#   scripts/sanitize.sh fuzz [seconds]        build/asan's libFuzzer targets only, each run for
#                                             [seconds] (default 20) on its corpus
# build/asan is configured with OPTRACK_FUZZ=ON: one ASan+UBSan build (with libFuzzer's
# coverage instrumentation, inert outside the fuzz targets) serves the suite and the fuzzers.
# Builds and runs under `nice -n 10` with JOBS (default 2) jobs. Tests spawn optrackd and
# optrack-solver: those are the sanitized binaries too, and they inherit the *_OPTIONS below.
# Every sanitizer report (from any process) is also written to build/<mode>/sanitizer-logs/;
# the script fails if one was written, even when the test that caused it passed.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
mode=${1:-}
shift || true
jobs=${JOBS:-2}
python=/usr/bin/python3
[ -x "$python" ] || python=$(command -v python3)
scripts/install-deps.sh
# clang-14 for all three modes (libFuzzer needs it; one compiler keeps the reports alike).
cc=${CC:-clang-14}
cxx=${CXX:-clang++-14}
common=(-G Ninja -DCMAKE_C_COMPILER="$cc" -DCMAKE_CXX_COMPILER="$cxx" -DOPTRACK_WERROR=OFF
        -DOPTRACK_BUILD_BENCH=OFF -DPython3_EXECUTABLE="$python")
supp="$root/scripts/sanitizers"

asan_flags="-O1 -gline-tables-only -fno-omit-frame-pointer -fsanitize=address,undefined -fno-sanitize-recover=undefined"
asan_cfg=(-DCMAKE_BUILD_TYPE=Debug -DCMAKE_CXX_FLAGS_DEBUG="$asan_flags" -DCMAKE_C_FLAGS_DEBUG="$asan_flags"
          -DOPTRACK_FUZZ=ON -DOPTRACK_BUILD_TESTS=ON)
targets=(all)
case "$mode" in
  asan)
    dir=build/asan
    cfg=("${asan_cfg[@]}" -DOPTRACK_FUZZ_SECONDS=20)
    ;;
  fuzz)
    dir=build/asan
    cfg=("${asan_cfg[@]}" -DOPTRACK_FUZZ_SECONDS="${1:-20}")
    targets=(optrack_fuzzers)
    ;;
  tsan)
    dir=build/tsan
    flags="-O1 -gline-tables-only -fno-omit-frame-pointer -fsanitize=thread"
    cfg=(-DCMAKE_BUILD_TYPE=Debug -DCMAKE_CXX_FLAGS_DEBUG="$flags" -DCMAKE_C_FLAGS_DEBUG="$flags"
         -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=thread" -DCMAKE_SHARED_LINKER_FLAGS="-fsanitize=thread"
         -DOPTRACK_BUILD_TESTS=ON)
    ;;
  *)
    sed -n '2,16p' "$0" >&2
    exit 2
    ;;
esac

logs="$root/$dir/sanitizer-logs/$mode"
export ASAN_OPTIONS="detect_leaks=1:halt_on_error=1:abort_on_error=0:detect_stack_use_after_return=1:strict_init_order=1:check_initialization_order=1:log_path=$logs/asan:log_exe_name=1"
export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1:log_path=$logs/ubsan:log_exe_name=1"
# (TSan's runtime reads UBSAN_OPTIONS too, whose log_path would then name its reports ubsan.*)
[ "$mode" = tsan ] && export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1"
export LSAN_OPTIONS="suppressions=$supp/lsan.supp:print_suppressions=0"
export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:history_size=4:suppressions=$supp/tsan.supp:log_path=$logs/tsan:log_exe_name=1"

nice -n 10 cmake -S . -B "$dir" "${common[@]}" "${cfg[@]}" >/dev/null
nice -n 10 cmake --build "$dir" -j "$jobs" --target "${targets[@]}"
rm -rf "$logs"
mkdir -p "$logs"
start=$(date +%s)
status=0
if [ "$mode" = fuzz ]; then
  (cd "$dir" && nice -n 10 ctest --output-on-failure -L fuzz -j "$jobs") || status=$?
else
  (cd "$dir" && nice -n 10 ctest --output-on-failure -j "$jobs" --timeout 1800 "$@") || status=$?
fi
echo "sanitize.sh $mode: ctest exit $status in $(( $(date +%s) - start )) s" >&2
if compgen -G "$logs/*" >/dev/null; then
  echo "sanitize.sh $mode: sanitizer reports in $logs:" >&2
  ls -l "$logs" >&2
  head -n 60 "$logs"/* >&2
  status=1
fi
exit "$status"
