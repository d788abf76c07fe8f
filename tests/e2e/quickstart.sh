#!/usr/bin/env bash
# End-to-end: what the README's curl quick start shows, against a fresh optrackd on an
# ephemeral port — upload R2's path, optimise it with R2's model and limits, poll, download
# the trajectory as CSV, check the traverse time against the reference.
# It also checks that the API and `optrack optimise` give the same traverse time.
# usage: quickstart.sh OPTRACKD REFERENCE_DIR OPTRACK_CLI
set -euo pipefail
optrackd=$1
ref=$2/R2.json
cli=$3
work=$(mktemp -d)
trap 'kill "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true; rm -rf "$work"' EXIT

# The server prints "listening on http://HOST:PORT" once bound: read that line (blocking,
# bounded), then ask /readyz. No fixed port, no sleep.
coproc SRV { exec "$optrackd" --port 0 --db "$work/optrack.db" 2> "$work/err"; }
pid=$SRV_PID
read -r -t 30 line <&"${SRV[0]}" || { cat "$work/err"; exit 1; }
base=$(grep -o 'http://[0-9.:]*' <<< "$line")
curl -sf --retry 20 --retry-connrefused --retry-delay 0 "$base/readyz" > /dev/null

python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); print(json.dumps({"name": d["name"], "s": d["s"], "q": d["q"]}))' "$ref" > "$work/path.json"
curl -sf -D "$work/h1" -o "$work/p.json" -X POST "$base/v1/paths" -H 'Content-Type: application/json' --data @"$work/path.json"
grep -qi '^HTTP/1.1 201' "$work/h1"
path_id=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["id"])' "$work/p.json")

python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); print(json.dumps({"path_id": sys.argv[2], "model": d["model"], "limits": d["limits"]}))' "$ref" "$path_id" > "$work/job.json"
curl -sf -D "$work/h2" -o "$work/j.json" -X POST "$base/v1/optimisations" -H 'Content-Type: application/json' --data @"$work/job.json"
grep -qi '^HTTP/1.1 202' "$work/h2"
location=$(grep -i '^Location:' "$work/h2" | tr -d '\r' | awk '{print $2}')

state=queued
for _ in $(seq 1 10); do
  curl -sf -o "$work/s.json" "$base$location?wait=30"
  state=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["state"])' "$work/s.json")
  case $state in succeeded|failed|canceled) break;; esac
done
[ "$state" = succeeded ] || { echo "job ended $state"; cat "$work/s.json"; exit 1; }
job_id=$(basename "$location")

curl -sf -o "$work/traj.csv" "$base/v1/optimisations/$job_id/trajectory?format=csv&dt=0.004"
head -1 "$work/traj.csv" | grep -q '^t,q1,q2,q3,q4,q5,q6,qd1'
curl -sf -o "$work/opt.json" "$base/v1/optimisations/$job_id"
"$cli" optimise --problem "$ref" > "$work/cli.json"
python3 - "$work/opt.json" "$work/traj.csv" "$ref" "$work/cli.json" <<'PY'
import csv, json, sys
opt = json.load(open(sys.argv[1]))
cli = json.load(open(sys.argv[4]))
assert cli["traverse_time_s"] == opt["result"]["traverse_time_s"], (cli, opt["result"])
T = opt["result"]["traverse_time_s"]
Tref = json.load(open(sys.argv[3]))["reference"]["traverse_time_s"]
rows = list(csv.reader(open(sys.argv[2])))[1:]
t_last = float(rows[-1][0])
err = abs(T / Tref - 1)
print(f"quickstart: traverse_time_s={T:.7f} reference={Tref} rel_err={err:.2e} samples={len(rows)} t_end={t_last:.6f}")
assert err <= 1e-4, err
assert abs(t_last - T) < 1e-12, (t_last, T)
assert len(rows) == int(T / 0.004) + 2 or len(rows) == int(T / 0.004) + 1
PY
echo "1 passed, 0 failed"
