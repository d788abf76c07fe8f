#!/usr/bin/env bash
# Installs what optrack needs (apt, a no-op when present), builds everything with warnings as
# errors (scripts/build.sh, the same build tree as scripts/run-server.sh) and runs every test
# (unit, API over real HTTP, end-to-end, contract) with CTest.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/build.sh
cd build/release
rc=0
ctest --output-on-failure -j "$(nproc)" --timeout 900 || rc=$?
if [ "$rc" != 0 ] && [ -f Testing/Temporary/LastTestsFailed.log ]; then
  # The failing tests' own assertions once more, last, where a truncated log still shows them.
  while IFS=: read -r _ name; do
    echo "=== failed: $name ==="
    awk -v t="Test: $name" '$0 ~ t"$" {on=1} on {print} on && /<end of output>/ {exit}' \
      Testing/Temporary/LastTest.log |
      grep -E -B3 -A8 'Failure|MISMATCH|contract: |FAILED|Segmentation|Abort|Traceback|rror:|Assert' |
      grep -v ' INFO ' | tail -n 60 || true
  done < Testing/Temporary/LastTestsFailed.log
fi
exit "$rc"
