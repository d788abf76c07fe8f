#!/usr/bin/env bash
# The command line's figures (docs/api.md, "Plots"): `optrack optimise --plot-dir` writes
# profile.svg and limits.svg, `optrack pipeline --out` its eight SVGs beside the JSON; each is
# well-formed XML (Debian's python3), has its axis labels with units, and no NaN.
# usage: cli_plots.sh OPTRACK SOURCE_DIR
set -euo pipefail
optrack=$1 src=$2
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fails=0
check() { if eval "$2"; then :; else echo "FAIL: $1"; fails=$((fails + 1)); fi; }
wellformed() { /usr/bin/python3 -c 'import sys, xml.dom.minidom; xml.dom.minidom.parse(sys.argv[1])' "$1"; }

"$optrack" optimise --problem "$src/reference/R2.json" --plot-dir "$tmp/r2" > /dev/null
for f in profile limits; do
  check "optimise --plot-dir wrote $f.svg" '[ -s "$tmp/r2/$f.svg" ]'
  check "$f.svg is well-formed" 'wellformed "$tmp/r2/$f.svg"'
done
check "profile.svg has the MVC and ṡ [1/s]" 'grep -q "maximum velocity curve" "$tmp/r2/profile.svg" && grep -q "ṡ \[1/s\]" "$tmp/r2/profile.svg"'
check "limits.svg has τ₆ [N·m] and the limits" 'grep -q "τ₆ \[N·m\]" "$tmp/r2/limits.svg" && grep -q ">limit</text>" "$tmp/r2/limits.svg"'
check "optimise --help names --plot-dir" '"$optrack" optimise --help | grep -q -- "--plot-dir DIR"'

"$optrack" pipeline --out "$tmp/p" > /dev/null 2>&1
for f in path profile limits speed tcp controls errors lambda; do
  check "pipeline wrote $f.svg" '[ -s "$tmp/p/$f.svg" ]'
  check "pipeline $f.svg is well-formed" 'wellformed "$tmp/p/$f.svg"'
  check "pipeline $f.svg has no NaN" '! grep -qi "nan" "$tmp/p/$f.svg"'
  check "pipeline $f.svg is under 300 kB" '[ "$(stat -c %s "$tmp/p/$f.svg")" -lt 307200 ]'
done
check "path.svg has the bar and the force arrows" 'grep -q "bar surface (true" "$tmp/p/path.svg" && grep -q "measured planar force direction" "$tmp/p/path.svg"'
check "profile.svg shows pure and weighted" 'grep -q "pure time-optimal" "$tmp/p/profile.svg" && grep -q "weighted profile" "$tmp/p/profile.svg"'
check "controls.svg has the torque limits" 'grep -q "torque limit" "$tmp/p/controls.svg"'
check "errors.svg in mrad" 'grep -q "e₁ \[mrad\]" "$tmp/p/errors.svg"'
check "pipeline --help names the SVGs" '"$optrack" pipeline --help | grep -q "lambda.svg"'
[ "$fails" -eq 0 ] || { echo "$fails failed"; exit 1; }
echo "cli plots: all passed"
