#!/usr/bin/env bash
# Installs what optrack needs (apt, a no-op when present), builds everything with warnings as
# errors (scripts/build.sh, the same build tree as scripts/run-server.sh) and runs every test
# (unit, API over real HTTP, end-to-end, contract) with CTest.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/build.sh
cd build/release
ctest --output-on-failure -j "$(nproc)" --timeout 900
