#!/usr/bin/env bash
# Installs what optrack needs (apt, a no-op when present), builds it in Release and starts
# optrackd on 127.0.0.1:8080 with its SQLite file under ./data. Extra arguments go to optrackd
# (e.g. --port 9000, --workers 4; see --help).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
cmake -S . -B build/release -G Ninja -DCMAKE_BUILD_TYPE=Release -DOPTRACK_BUILD_TESTS=OFF \
      -DOPTRACK_BUILD_BENCH=OFF >/dev/null
cmake --build build/release --target optrackd optrack optrack-solver
mkdir -p data
exec build/release/bin/optrackd --db data/optrack.db "$@"
