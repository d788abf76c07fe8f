#!/usr/bin/env bash
# Start-up of the `optrack` CLI against a small program linked to the same engine
# (bench/startup_reference.cpp), measured in the same run in interleaved rounds, and what the
# dynamic loader does for each; then `optrack optimise` on a 64,000-point grid with and
# without --out (the complete result is built only for --out).
#   bench/startup_bench.sh [BUILD_DIR] [ROUNDS]   (default build/release, 4; needs perf)
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${1:-build/release}/bin
rounds=${2:-4}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

msec() {  # mean wall time [ms] of N runs of a command (perf stat -r N)
  local n=$1; shift
  perf stat -r "$n" -x, -e task-clock "$@" 2>&1 >/dev/null | awk -F, '/task-clock/ {t = $1} END {printf "%.2f", t}'
}
wall() {  # wall time [ms] of one run
  local t0 t1
  t0=$(date +%s%N); "$@" >/dev/null; t1=$(date +%s%N)
  awk -v d=$((t1 - t0)) 'BEGIN {printf "%.1f", d / 1e6}'
}

echo "shared objects loaded: optrack $(ldd "$bin/optrack" | wc -l), reference $(ldd "$bin/optrack_startup_reference" | wc -l)"
for p in optrack optrack_startup_reference; do
  LD_DEBUG=statistics "$bin/$p" --help 2>&1 >/dev/null | awk -v p="$p" \
    '/total startup time in dynamic loader/ {c = $(NF-1)} /number of relocations:/ {r = $NF}
     END {printf "  %s: %s cycles in the dynamic loader, %s relocations\n", p, c, r}'
done
echo "--- CPU time per start (perf stat task-clock, mean of 200), $rounds interleaved rounds"
for r in $(seq "$rounds"); do
  a=$(msec 200 "$bin/optrack" --help)
  b=$(msec 200 "$bin/optrack_startup_reference")
  echo "round $r: optrack --help $a ms, reference $b ms, ratio $(awk -v a="$a" -v b="$b" 'BEGIN {printf "%.2f", a / b}')"
done

python3 - > "$work/p.json" <<'PY'
import json, math
q = [[0.5 * math.sin(3 * s), s - 0.2 * s * s] for s in [i / 59 for i in range(60)]]
print(json.dumps({"q": q, "model": {"inertia": [[1, 0.1], [0.1, 0.5]]},
                  "limits": {"torque_min": [-2, -1], "torque_max": [2, 1.5]},
                  "options": {"grid_points": 64000}}))
PY
echo "--- optrack optimise, 64,000 grid points: wall time of one run, $rounds rounds"
for r in $(seq "$rounds"); do
  a=$(wall "$bin/optrack" optimise --problem "$work/p.json")
  b=$(wall "$bin/optrack" optimise --problem "$work/p.json" --out "$work/r.json")
  echo "round $r: without --out $a ms, with --out $b ms"
done
