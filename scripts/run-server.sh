#!/usr/bin/env bash
# Installs what optrack needs (apt, a no-op when present), builds it in Release
# (scripts/build.sh) and starts optrackd on 127.0.0.1:8080 with its SQLite file under ./data.
# Extra arguments go to optrackd (e.g. --port 9000, --workers 4, --config FILE; see --help).
set -euo pipefail
cd "$(dirname "$0")/.."
# --help answers at once once optrackd is built (before that, after the first build).
if [[ " $* " == *" --help "* || " $* " == *" -h "* ]] && [ -x build/release/bin/optrackd ]; then
  exec build/release/bin/optrackd --help
fi
scripts/build.sh optrackd optrack optrack-solver
mkdir -p data
exec build/release/bin/optrackd --db data/optrack.db "$@"
