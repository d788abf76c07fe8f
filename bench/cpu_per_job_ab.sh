#!/usr/bin/env bash
# Server CPU per small job of two optrackd builds, alternating (docs/performance.md §4.3):
# each round starts each build on a fresh database with 2 workers, runs 20 small jobs to warm
# up, then `perf stat` (task-clock, context switches) of the server around 600 small jobs from
# 4 clients (bench/small_jobs.py), and prints one line per build and round, then the medians.
#   bench/cpu_per_job_ab.sh A_OPTRACKD B_OPTRACKD [ROUNDS]   (default 5; needs perf)
# Hold `flock /tmp/optrack-bench.lock` around it on a shared machine.
set -euo pipefail
cd "$(dirname "$0")/.."
a=$1 b=$2 rounds=${3:-5}
command -v perf >/dev/null || { echo "perf missing: apt-get install linux-perf" >&2; exit 1; }
work=$(mktemp -d)
pid=
trap '[ -n "$pid" ] && kill "$pid" 2>/dev/null; wait 2>/dev/null; rm -rf "$work"' EXIT
hz=$(getconf CLK_TCK)
one() {  # $1 = label, $2 = optrackd
  local db="$work/db-$RANDOM" base pp u0 s0 u1 s1 rate
  coproc SRV { exec "$2" --port 0 --db "$db.db" --workers 2 --queue-max 100000 2>/dev/null; }
  pid=$SRV_PID
  read -r -t 30 line <&"${SRV[0]}"
  base=$(grep -o 'http://[0-9.:]*' <<< "$line")
  curl -sf --retry 20 --retry-connrefused --retry-delay 0 "$base/readyz" >/dev/null
  python3 bench/small_jobs.py run "$base" 20 warm-up >/dev/null
  read -r u0 s0 < <(awk '{print $14, $15}' "/proc/$pid/stat")
  perf stat -e task-clock,context-switches -p "$pid" -o "$work/perf" &
  pp=$!
  sleep 0.2
  rate=$(python3 bench/small_jobs.py run "$base" 600 measured 4 | grep -o '= [0-9]* jobs/s' | grep -o '[0-9]*')
  kill -INT "$pp"; wait "$pp" 2>/dev/null || true
  read -r u1 s1 < <(awk '{print $14, $15}' "/proc/$pid/stat")
  kill "$pid"; wait "$pid" 2>/dev/null || true
  pid=
  awk -v l="$1" -v u=$((u1 - u0)) -v s=$((s1 - s0)) -v hz="$hz" -v r="$rate" -v load="$(cut -d' ' -f1 /proc/loadavg)" \
      -v tc="$(awk '/task-clock/ {gsub(",", "", $1); print $1}' "$work/perf")" \
      -v cs="$(awk '/context-switches/ {gsub(",", "", $1); print $1}' "$work/perf")" \
      'BEGIN {printf "%s %.3f ms CPU/job (perf task-clock; /proc: user %.2f, system %.2f) %s jobs/s %.1f context switches/job load %s\n", l, tc / 600, u / hz * 1e3 / 600, s / hz * 1e3 / 600, r, cs / 600, load}' |
    tee -a "$work/rows"
}
for r in $(seq "$rounds"); do
  one A "$a"
  one B "$b"
done
python3 - "$work/rows" <<'PY'
import sys, statistics as st
rows = [l.split() for l in open(sys.argv[1]) if l.strip()]
for lab in ("A", "B"):
    v = [float(r[1]) for r in rows if r[0] == lab]
    print(f"median {lab}: {st.median(v):.3f} ms CPU/job ({min(v):.3f}-{max(v):.3f}, {len(v)} rounds)")
a = [float(r[1]) for r in rows if r[0] == "A"]
b = [float(r[1]) for r in rows if r[0] == "B"]
print(f"B used less than A in {sum(y < x for x, y in zip(a, b))} of {len(a)} rounds")
PY
