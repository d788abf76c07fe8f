#!/usr/bin/env bash
# Instructions per small job in optrackd, counted by callgrind (repeatable on a loaded machine,
# where CPU time is not): optrackd under valgrind --tool=callgrind with 2 workers, 10 small
# reachability jobs to warm up, the counters zeroed, then N jobs submitted one after the other
# (POST, then each one's GET ?wait) and the counters dumped. User-space instructions only: the
# kernel's part (write, fsync) is not in them; bench/http_bench.sh gives the CPU time.
#   bench/job_callgrind.sh [BUILD_DIR] [N]   (default build/release, 100)
#   OPTRACKD=/path/to/optrackd bench/job_callgrind.sh ...   (another build, e.g. an older one)
# Prints the instructions per job and the 25 functions (inclusive) that cost the most; the
# dump stays in $OUT (default a temporary folder, removed) for callgrind_annotate.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${1:-build/release}/bin
n=${2:-100}
optrackd=${OPTRACKD:-$bin/optrackd}
command -v valgrind >/dev/null || { echo "valgrind missing: apt-get install valgrind" >&2; exit 1; }
work=$(mktemp -d)
out=${OUT:-$work}
pid=
trap '[ -n "$pid" ] && kill "$pid" 2>/dev/null; wait 2>/dev/null; rm -rf "$work"' EXIT

coproc SRV { exec valgrind --tool=callgrind --collect-atstart=yes --callgrind-out-file="$out/callgrind.out.%p" \
  "$optrackd" --port 0 --db "$work/cg.db" --workers 2 --queue-max 100000 2>"$work/valgrind.log"; }
pid=$SRV_PID
read -r -t 120 line <&"${SRV[0]}"
base=$(grep -o 'http://[0-9.:]*' <<< "$line")
curl -sf --retry 60 --retry-connrefused --retry-delay 1 "$base/readyz" >/dev/null

run_jobs() { python3 bench/small_jobs.py run "$base" "$1" "$2" >/dev/null; }  # $1 = count, $2 = label

run_jobs 10 warm-up
callgrind_control -z "$pid" >/dev/null
run_jobs "$n" measured
callgrind_control -d "jobs" "$pid" >/dev/null
sleep 1
dump=$(ls "$out"/callgrind.out.*.1)
total=$(awk '/^summary:|^totals:/ {print $2; exit}' "$dump")
echo "optrackd: $n small reachability jobs (submit, run, GET ?wait), 2 workers:" \
     "$(awk -v t="$total" -v n="$n" 'BEGIN {printf "%.0f", t / n}') instructions per job (callgrind, user space)"
callgrind_annotate --inclusive=yes "$dump" 2>/dev/null | awk 'NR > 1 && /^ *[0-9,]+ / {print; if (++k == 25) exit}' |
  sed -E 's/\(([^()]|\([^()]*\))*\)//g' | cut -c1-160
