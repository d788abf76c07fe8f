#!/usr/bin/env bash
# HTTP and job-throughput benchmark of optrackd on loopback (bounded in time).
#   bench/http_bench.sh [BUILD_DIR]    (default build/release; needs wrk: apt-get install wrk)
# Prints: req/s and p50/p99 of GET /v1/jobs/{id} with 16 and 64 connections; time to submit
# 1,000 jobs; end-to-end throughput of small optimisation jobs with 1 and 2 workers; idle RSS.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${1:-build/release}/bin
command -v wrk >/dev/null || { echo "wrk missing: apt-get install wrk" >&2; exit 1; }
work=$(mktemp -d)
pids=()
trap 'for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null; rm -rf "$work"' EXIT

start_server() {  # $1 = workers; sets base, pid
  coproc SRV { exec "$bin/optrackd" --port 0 --db "$work/db-$1-$RANDOM.db" --workers "$1" --queue-max 100000 2>/dev/null; }
  pid=$SRV_PID
  pids+=("$pid")
  read -r -t 30 line <&"${SRV[0]}"
  base=$(grep -o 'http://[0-9.:]*' <<< "$line")
  curl -sf --retry 20 --retry-connrefused --retry-delay 0 "$base/readyz" >/dev/null
}

python3 - > "$work/small.json" <<'PY'
import json, math
q = [[0.5 * math.sin(3 * s), s - 0.2 * s * s] for s in [i / 59 for i in range(60)]]
print(json.dumps({"q": q, "model": {"inertia": [[1, 0.1], [0.1, 0.5]]},
                  "limits": {"torque_min": [-2, -1], "torque_max": [2, 1.5]}}))
PY

start_server 2
idle_rss_kb=$(awk '/VmRSS/ {print $2}' /proc/$pid/status)
echo "idle RSS: $((idle_rss_kb / 1024)) MiB ($idle_rss_kb kB)"
id=$(curl -sf -X POST "$base/v1/optimisations" -H 'Content-Type: application/json' --data @"$work/small.json" \
     | python3 -c 'import json,sys; print(json.load(sys.stdin)["id"])')
curl -sf "$base/v1/jobs/$id?wait=10" >/dev/null
for c in 16 64; do
  echo "--- GET /v1/jobs/{id}, $c connections, 2 wrk threads, 8 s"
  wrk -t2 -c"$c" -d8s --latency "$base/v1/jobs/$id" | grep -E 'Requests/sec|50%|99%|Socket errors|Non-2xx'
done

# Submitting 1,000 jobs: 4 parallel curl loops (keep-alive per loop), timed end to end.
python3 - "$base" "$work/small.json" 1000 > "$work/submit.txt" <<'PY'
import sys, time, json, http.client, threading, urllib.parse
base, body, n = sys.argv[1], open(sys.argv[2]).read(), int(sys.argv[3])
u = urllib.parse.urlparse(base)
ids, lock = [], threading.Lock()
def worker(k):
    c = http.client.HTTPConnection(u.hostname, u.port)
    for _ in range(k):
        c.request("POST", "/v1/optimisations", body, {"Content-Type": "application/json"})
        r = c.getresponse(); data = r.read()
        assert r.status == 202, (r.status, data[:200])
        with lock: ids.append(json.loads(data)["id"])
t0 = time.time()
ts = [threading.Thread(target=worker, args=(n // 4,)) for _ in range(4)]
[t.start() for t in ts]; [t.join() for t in ts]
print(f"submitted {len(ids)} jobs in {time.time() - t0:.2f} s")
PY
cat "$work/submit.txt"

for w in 1 2; do
  start_server "$w"
  python3 - "$base" "$work/small.json" 300 <<PY
import sys, time, json, http.client, urllib.parse
base, body, n = sys.argv[1], open(sys.argv[2]).read(), int(sys.argv[3])
u = urllib.parse.urlparse(base)
c = http.client.HTTPConnection(u.hostname, u.port)
t0 = time.time(); ids = []
for _ in range(n):
    c.request("POST", "/v1/optimisations", body, {"Content-Type": "application/json"})
    r = c.getresponse(); ids.append(json.loads(r.read())["id"])
for i in ids:
    while True:
        c.request("GET", f"/v1/jobs/{i}?wait=30"); j = json.loads(c.getresponse().read())
        if j["done"]: break
dt = time.time() - t0
print(f"$w worker(s): {n} small optimisation jobs end to end in {dt:.2f} s = {n / dt:.0f} jobs/s")
PY
done
