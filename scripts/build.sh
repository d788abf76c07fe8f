#!/usr/bin/env bash
# Installs what optrack needs (apt, a no-op when present) and builds it in build/release:
# Release, warnings as errors, tests and benchmarks configured. The two README commands both
# build through here, so the second reuses everything the first compiled.
#   scripts/build.sh                 # everything (tests, benchmarks)
#   scripts/build.sh TARGET...       # only these targets (e.g. optrackd optrack optrack-solver)
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
# Debian's own interpreter for the Python test tools, whatever python3 comes first on PATH.
python=/usr/bin/python3
[ -x "$python" ] || python=$(command -v python3)
cmake -S . -B build/release -G Ninja -DCMAKE_BUILD_TYPE=Release -DOPTRACK_WERROR=ON \
      -DOPTRACK_BUILD_TESTS=ON -DOPTRACK_BUILD_BENCH=ON -DPython3_EXECUTABLE="$python" >/dev/null
if [ $# -gt 0 ]; then
  cmake --build build/release -j "$(nproc)" --target "$@"
else
  cmake --build build/release -j "$(nproc)"
fi
