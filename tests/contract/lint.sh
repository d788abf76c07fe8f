#!/usr/bin/env bash
# Redocly CLI's `recommended` ruleset on api/openapi.yaml: fails on any error or warning.
set -euo pipefail
src=$(cd "$(dirname "$0")" && pwd)
cd "$src"
set +e
node_modules/.bin/redocly lint --extends=recommended --format=summary ../../api/openapi.yaml >lint.out 2>&1
rc=$?
set -e
cat lint.out
if [ $rc -ne 0 ] || grep -qiE '^(warning|error) ' lint.out || ! grep -q 'Your API description is valid' lint.out \
   || grep -q 'You have [0-9]* warning' lint.out; then
  rm -f lint.out
  echo "redocly lint: problems (above)" >&2
  exit 1
fi
rm -f lint.out
echo "redocly lint (recommended): 0 errors, 0 warnings"
