#!/usr/bin/env bash
# Installs what optrack needs (apt, a no-op when present), builds everything with warnings as
# errors and runs every test (unit, API over real HTTP, end-to-end, contract) with CTest.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
cmake -S . -B build/test -G Ninja -DCMAKE_BUILD_TYPE=Release -DOPTRACK_WERROR=ON >/dev/null
cmake --build build/test -j "$(nproc)"
cd build/test
ctest --output-on-failure -j "$(nproc)" --timeout 900
