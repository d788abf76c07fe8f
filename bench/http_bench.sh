#!/usr/bin/env bash
# HTTP and job-throughput benchmark of optrackd on loopback (bounded in time), each figure next
# to a reference measured in the same run.
#   bench/http_bench.sh [BUILD_DIR] [ROUNDS]   (default build/release, 4; needs wrk and taskset)
#   OPTRACKD=/path/to/optrackd bench/http_bench.sh ...   (another optrackd, e.g. an older build,
#                                                         against the same references)
#   BEFORE=/path/to/optrackd bench/http_bench.sh ...   (status reads: also an older optrackd, in the
#                                                       same interleaved rounds, label "before")
#   WRK_NICE=0 bench/http_bench.sh ...  (wrk at the default priority; it runs at nice -10)
#   PARTS=jobs bench/http_bench.sh ...   (only the job figures; PARTS=reads only the status reads)
#   KEEPALIVE_MAX=100 bench/http_bench.sh ...  (requests per keep-alive connection of optrackd and
#                                               the bare server; default optrackd's, 1000)
# Status reads: optrackd and a bare cpp-httplib server with optrackd's connection settings
# (bench/bare_httplib_server.cpp) serving the same body, each pinned to CPU 0 with wrk on CPU 1,
# in interleaved rounds of GET /v1/jobs/{id} (a terminal job) at 16 and 64 connections; prints
# req/s, p50/p99/max, server CPU per request and the kernel's listen-queue overflows of each
# round, then the medians (p99's range, the largest max, the overflows summed) and the ratio.
# Jobs: submit -> succeeded of one small reachability job against its run time; then 300 small
# jobs end to end with 1 and 2 workers (not pinned), with server CPU and bytes written per job,
# and 600 from four clients at once with 2 workers.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${1:-build/release}/bin
rounds=${2:-4}
optrackd=${OPTRACKD:-$bin/optrackd}
parts=${PARTS:-reads,jobs}
command -v wrk >/dev/null || { echo "wrk missing: apt-get install wrk" >&2; exit 1; }
work=$(mktemp -d)
pids=()
trap 'for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null; rm -rf "$work"' EXIT
hz=$(getconf CLK_TCK)
# wrk runs at nice -10 (WRK_NICE): on a machine shared with builds, a wrk at the default
# priority got as little as 13 % of its core at 64 connections, and the figures were the load
# generator's (the bare library: 3,500 req/s, p99 40 ms; with wrk at -10: 16,000-21,000 and
# 18-28 ms). The servers keep the default priority.
wrk_nice=${WRK_NICE:--10}

keepalive_max=${KEEPALIVE_MAX:-1000}
start_server() {  # $1 = workers, $2 = CPU list ("" = any), [$3 = binary]; sets base, pid
  local pin=() exe=${3:-$optrackd} more=()
  [ -n "$2" ] && pin=(taskset -c "$2")
  # (an older optrackd, BEFORE=, has its own keep-alive count and may not know the flag)
  [ "$exe" = "$optrackd" ] && more=(--keepalive-max-requests "$keepalive_max")
  coproc SRV { exec "${pin[@]}" "$exe" --port 0 --db "$work/db-$1-$RANDOM.db" --workers "$1" --queue-max 100000 "${more[@]}" 2>/dev/null; }
  pid=$SRV_PID
  pids+=("$pid")
  read -r -t 30 line <&"${SRV[0]}"
  base=$(grep -o 'http://[0-9.:]*' <<< "$line")
  curl -sf --retry 20 --retry-connrefused --retry-delay 0 "$base/readyz" >/dev/null
}

cpu_ticks() { awk '{print $14 + $15}' "/proc/$1/stat"; }  # utime + stime of a process
# Connections the kernel dropped for a full accept queue, machine-wide (TcpExt ListenOverflows).
listen_overflows() {
  awk '/^TcpExt:/ {if (!h) {for (i = 1; i <= NF; i++) k[i] = $i; h = 1}
                   else for (i = 1; i <= NF; i++) if (k[i] == "ListenOverflows") print $i}' /proc/net/netstat
}

# One wrk run: $1 = label, $2 = url, $3 = connections, $4 = server pid. Prints one line:
# label conns req/s p50_ms p99_ms cpu_us_per_request max_ms listen_overflows wrk_cpu_%
# (wrk_cpu_%: wrk's CPU time over its 6 s, of its one core: near 100 the load generator, not the
# server, is the bottleneck, and its own queueing shows up as latency)
wrk_round() {
  local t0 t1 o0 o1 out rps reqs p50 p99 max wrk_cpu
  t0=$(cpu_ticks "$4")
  o0=$(listen_overflows)
  out=$(/usr/bin/time -f 'wrk-cpu %U %S' nice -n "$wrk_nice" taskset -c 1 wrk -t2 -c"$3" -d6s --latency "$2" 2>&1)
  o1=$(listen_overflows)
  t1=$(cpu_ticks "$4")
  wrk_cpu=$(awk '$1=="wrk-cpu" {printf "%.0f", ($2 + $3) / 6 * 100}' <<< "$out")
  rps=$(awk '/Requests\/sec/ {print $2}' <<< "$out")
  reqs=$(awk '/requests in/ {print $1}' <<< "$out")
  to_ms() { awk '{v=$1; if (v ~ /us$/) {sub(/us/,"",v); v/=1000} else if (v ~ /ms$/) {sub(/ms/,"",v)} else if (v ~ /s$/) {sub(/s/,"",v); v*=1000}; printf "%.2f", v}'; }
  p50=$(awk '$1=="50%" {print $2}' <<< "$out" | to_ms)
  p99=$(awk '$1=="99%" {print $2}' <<< "$out" | to_ms)
  max=$(awk '$1=="Latency" {print $4; exit}' <<< "$out" | to_ms)
  if grep -q -E 'Socket errors|Non-2xx' <<< "$out"; then grep -E 'Socket errors|Non-2xx' <<< "$out" >&2; fi
  echo "$1 $3 $rps $p50 $p99 $(awk -v d=$((t1 - t0)) -v n="$reqs" -v hz="$hz" 'BEGIN {printf "%.1f", d / hz * 1e6 / n}') $max $((o1 - o0)) $wrk_cpu"
}

python3 bench/small_jobs.py body > "$work/small.json"

# --- status reads, optrackd against the bare library, same body, interleaved rounds ---------
if [[ $parts == *reads* ]]; then
finished_job() {  # a terminal small job on the server at $base; prints its id
  local i
  i=$(curl -sf -X POST "$base/v1/optimisations" -H 'Content-Type: application/json' --data @"$work/small.json" \
      | python3 -c 'import json,sys; print(json.load(sys.stdin)["id"])')
  curl -sf "$base/v1/jobs/$i?wait=10" >/dev/null
  echo "$i"
}
servers=(optrackd bare)
if [ -n "${BEFORE:-}" ]; then
  start_server 2 0 "$BEFORE"
  before_pid=$pid
  before_url=$base/v1/jobs/$(finished_job)
  servers+=(before)
fi
start_server 2 0
opt_pid=$pid
opt_base=$base
id=$(finished_job)
curl -sf "$base/v1/jobs/$id" > "$work/body.json"
echo "status read body: $(wc -c < "$work/body.json") bytes"
coproc BARE { exec taskset -c 0 "$bin/optrack_bare_httplib_server" "$work/body.json" 64 "$keepalive_max"; }
bare_pid=$BARE_PID
pids+=("$bare_pid")
read -r -t 30 line <&"${BARE[0]}"
bare_base=$(grep -o 'http://[0-9.:]*' <<< "$line")
cmp -s <(curl -sf "$bare_base/v1/jobs/$id") "$work/body.json" || { echo "bare body differs" >&2; exit 1; }
echo "--- GET /v1/jobs/{id}: server on CPU 0, wrk -t2 on CPU 1, 6 s per run, $rounds interleaved rounds"
echo "server conns req/s p50_ms p99_ms cpu_us/req max_ms listen_overflows wrk_cpu_% (load $(cut -d' ' -f1-3 /proc/loadavg))"
for r in $(seq "$rounds"); do
  for c in 16 64; do
    wrk_round optrackd "$opt_base/v1/jobs/$id" "$c" "$opt_pid" | tee -a "$work/reads.txt"
    wrk_round bare "$bare_base/v1/jobs/$id" "$c" "$bare_pid" | tee -a "$work/reads.txt"
    if [ -n "${BEFORE:-}" ]; then wrk_round before "$before_url" "$c" "$before_pid" | tee -a "$work/reads.txt"; fi
  done
done
python3 - "$work/reads.txt" "${servers[@]}" <<'PY'
import sys, statistics as st
rows = [l.split() for l in open(sys.argv[1]) if l.strip()]
servers = sys.argv[2:]
for c in ("16", "64"):
    med = {}
    for s in servers:
        rs = [r for r in rows if r[0] == s and r[1] == c]
        rps = [float(r[2]) for r in rs]
        med[s] = (st.median(rps), st.median(float(r[4]) for r in rs), st.median(float(r[5]) for r in rs),
                  (max(rps) - min(rps)) / st.median(rps) * 100, st.median(float(r[3]) for r in rs),
                  max(float(r[6]) for r in rs), sum(int(r[7]) for r in rs),
                  min(float(r[4]) for r in rs), max(float(r[4]) for r in rs),
                  st.median(float(r[8]) for r in rs))
    o, b = med["optrackd"], med["bare"]
    line = lambda n, m: (f"{n} {m[0]:.0f} req/s (p50 {m[4]:.2f} ms, p99 {m[1]:.2f} ms [{m[7]:.2f}-{m[8]:.2f}], "
                         f"max {m[5]:.1f} ms, {m[2]:.1f} us CPU/req, spread {m[3]:.1f} %, {m[6]} listen overflows, wrk {m[9]:.0f} % CPU)")
    print(f"median, {c} connections: {line('optrackd', o)}, {line('bare', b)}: ratio {o[0] / b[0]:.2f}")
    if "before" in med:
        print(f"  and {line('before', med['before'])}: ratio to bare {med['before'][0] / b[0]:.2f}, "
              f"optrackd / before {o[0] / med['before'][0]:.2f}")
PY
kill "$bare_pid" "$opt_pid" ${before_pid:-} 2>/dev/null || true
fi
[[ $parts == *jobs* ]] || exit 0

# --- one small job, submit -> succeeded, against its run time -------------------------------
start_server 2 ""
python3 - "$base" "$work/small.json" <<'PY'
import sys, time, json, http.client, urllib.parse, statistics as st, re
base, body = sys.argv[1], open(sys.argv[2]).read()
u = urllib.parse.urlparse(base)
c = http.client.HTTPConnection(u.hostname, u.port)
def run_ms():
    c.request("GET", "/metrics"); m = c.getresponse().read().decode()
    s = float(re.search(r"^optrack_job_run_seconds_sum (\S+)", m, re.M).group(1))
    n = float(re.search(r"^optrack_job_run_seconds_count (\S+)", m, re.M).group(1))
    return s, n
lat, runs = [], []
for _ in range(30):
    s0, n0 = run_ms()
    t0 = time.perf_counter()
    c.request("POST", "/v1/optimisations", body, {"Content-Type": "application/json"})
    i = json.loads(c.getresponse().read())["id"]
    c.request("GET", f"/v1/jobs/{i}?wait=10"); j = json.loads(c.getresponse().read())
    lat.append((time.perf_counter() - t0) * 1e3)
    assert j["state"] == "succeeded", j
    s1, n1 = run_ms(); runs.append((s1 - s0) / (n1 - n0) * 1e3)
print(f"one small job, submit -> succeeded (30 in a row): p50 {st.median(lat):.1f} ms, "
      f"its run {st.median(runs):.1f} ms (p50)")
PY
kill "$pid" 2>/dev/null || true

# --- the reference of job throughput: SQLite alone, WAL, synchronous=FULL, in the same file
# system, doing one small job's writes as optrackd made them before P9 items 3-4 (its row
# inserted, claimed, finished with a 107 kB result row: 3 transactions) one job after the other.
# Kept so, a fixed yardstick of the machine's commits across runs and builds: optrackd now
# writes 2 transactions per job while it has work and a 42 kB profile (docs/performance.md §4).
ref=$(python3 - "$work/ref.db" <<'PY'
import sqlite3, sys, time, os
c = sqlite3.connect(sys.argv[1], isolation_level=None)
c.execute("pragma journal_mode=wal"); c.execute("pragma synchronous=full")
c.execute("create table jobs(id integer primary key, state text, request text, summary text)")
c.execute("create table results(id integer primary key, result text, profile blob)")
req, res, blob = "x" * 2500, "y" * 3100, os.urandom(107570)
n, t0 = 300, time.perf_counter()
for i in range(n):
    c.execute("begin immediate"); c.execute("insert into jobs values(?, 'queued', ?, null)", (i, req)); c.execute("commit")
    c.execute("begin immediate"); c.execute("update jobs set state = 'running' where id = ?", (i,)); c.execute("commit")
    c.execute("begin immediate"); c.execute("update jobs set state = 'succeeded', summary = ? where id = ?", ("s" * 400, i))
    c.execute("insert into results values(?, ?, ?)", (i, res, blob)); c.execute("commit")
dt = time.perf_counter() - t0
print(f"reference: SQLite alone, 3 WAL FULL transactions per job: {n / dt:.0f} jobs/s ({dt / n / 3 * 1e3:.2f} ms per commit)")
PY
)
echo "$ref"
ref_rate=$(grep -o '[0-9]* jobs/s' <<< "$ref" | grep -o '^[0-9]*')
# One run of bench/small_jobs.py with its rate as a ratio to the reference: $@ = its arguments.
jobs_run() {
  local out
  out=$(python3 bench/small_jobs.py run "$@")
  echo "$out; ratio to the reference $(awk -v r="$(grep -o '[0-9]* jobs/s' <<< "$out" | grep -o '^[0-9]*')" -v f="$ref_rate" 'BEGIN {printf "%.2f", r / f}')"
}

# --- small jobs end to end, 1 and 2 workers (BEFORE=: the older optrackd right after each) ----
jobs_servers=("$optrackd")
[ -n "${BEFORE:-}" ] && jobs_servers+=("$BEFORE")
for w in 1 2; do
  for exe in "${jobs_servers[@]}"; do
  label="$w worker(s)"
  [ "$exe" != "$optrackd" ] && label="before, $label"
  start_server "$w" "" "$exe"
  read -r u0 s0 < <(awk '{print $14, $15}' "/proc/$pid/stat")
  b0=$(awk '/^write_bytes/ {print $2}' "/proc/$pid/io")
  jobs_run "$base" 300 "$label"
  read -r u1 s1 < <(awk '{print $14, $15}' "/proc/$pid/stat")
  b1=$(awk '/^write_bytes/ {print $2}' "/proc/$pid/io")
  awk -v u=$((u1 - u0)) -v s=$((s1 - s0)) -v hz="$hz" -v b=$((b1 - b0)) 'BEGIN {printf "  server CPU per job (submit, run, reads): %.2f ms (user %.2f, system %.2f); written per job: %.0f kB (%.0f pages of 4 KiB)\n", (u + s) / hz * 1e3 / 300, u / hz * 1e3 / 300, s / hz * 1e3 / 300, b / 1024 / 300, b / 4096 / 300}'
  if [ "$w" = 2 ]; then
    # The same server with four clients submitting at once (each waiting for its own answers):
    # the server's capacity rather than one client's round trip per POST.
    jobs_run "$base" 600 "$label" 4
  fi
  kill "$pid" 2>/dev/null || true
  done
done
idle_rss_kb=$(awk '/VmRSS/ {print $2}' /proc/$pid/status 2>/dev/null || echo 0)
