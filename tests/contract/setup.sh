#!/usr/bin/env bash
# Installs the contract tools (Redocly CLI, openapi-typescript, openapi-fetch,
# openapi-typescript-codegen, TypeScript) into tests/contract/node_modules with `npm ci`
# against the committed package-lock.json: a test-setup step (CTest fixture contract_node),
# never part of building the C++ code. A no-op while node_modules matches the lockfile.
# Node 18 (Debian 12's nodejs) or newer; scripts/install-deps.sh installs nodejs and npm.
# With a folder as argument, the same for that folder's package.json and lockfile (the browser
# tests: tests/browser).
set -euo pipefail
cd "${1:-$(dirname "$0")}"
exec 9>.setup.lock
flock 9
want=$(sha256sum package-lock.json | cut -d' ' -f1)
stamp=node_modules/.optrack-lock-sha256
if [ "$(cat "$stamp" 2>/dev/null || true)" = "$want" ]; then
  exit 0
fi
echo "contract setup: npm ci (node $(node --version), npm $(npm --version))" >&2
# No install scripts: none of these tools needs one (core-js's only prints a banner).
npm ci --no-audit --no-fund --ignore-scripts --loglevel=error
echo "$want" > "$stamp"
