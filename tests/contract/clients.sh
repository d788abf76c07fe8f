#!/usr/bin/env bash
# Generates TypeScript clients from api/openapi.yaml into OUTDIR and compiles them with
# strict tsc: openapi-typescript's types with openapi-fetch (and the pipeline script that
# drives a real optrackd through them, tests/contract/pipeline.mts), and
# openapi-typescript-codegen's fetch client. The script may not assert types (`as X`,
# `<X>value`): every value must be typed by the document.
#   tests/contract/clients.sh OUTDIR
set -euo pipefail
src=$(cd "$(dirname "$0")" && pwd)
doc="$src/../../api/openapi.yaml"
out=$1
rm -rf "$out"
mkdir -p "$out/generated"
ln -s "$src/node_modules" "$out/node_modules"
cp "$src/pipeline.mts" "$src/tsconfig.json" "$src/tsconfig.codegen.json" "$out/"
if grep -vE '^\s*(//|import )' "$src/pipeline.mts" | grep -nE '[]A-Za-z0-9_)]\s+as\s+[A-Za-z{(]|(=|\(|return|,)\s*<[A-Z][A-Za-z]*>'; then
  echo "clients: pipeline.mts asserts a type (above); type it from the document instead" >&2
  exit 1
fi
cd "$out"
node_modules/.bin/openapi-typescript "$doc" -o generated/optrack.d.ts --silent
node node_modules/openapi-typescript-codegen/bin/index.js --input "$doc" --output generated/codegen --client fetch
node_modules/.bin/tsc -p tsconfig.json
node_modules/.bin/tsc -p tsconfig.codegen.json
echo "clients: openapi-typescript + openapi-fetch (pipeline.mts) and openapi-typescript-codegen compile under strict tsc"
