#!/usr/bin/env bash
# `optrack track --egm` against `optrack egm-peer` (issue 18, docs/egm.md §6): two processes
# speaking EGM over UDP on 127.0.0.1. A velocity-reference plan is tracked through the protocol
# to the end (the controller in real time; generous slack, the test is about the commands, not
# the machine's load), every speed reference the peer received was within the velocity limits,
# and a controller with its motors off is refused (exit 2, the reason named) with nothing moved;
# then `optrack identify --egm` against `optrack egm-peer --bar` (the identification cell).
# usage: cli_egm.sh OPTRACK PYTHON3
set -euo pipefail
optrack=$1 python=$2
tmp=$(mktemp -d)
peer=""
cleanup() { [ -n "$peer" ] && kill "$peer" 2>/dev/null; rm -rf "$tmp"; }
trap cleanup EXIT
"$python" - "$tmp/problem.json" <<'PY'
import json, sys
a = [0.0, 0.3, 0.2, 0.0, 0.8, 0.0]; b = [0.6, 0.6, -0.1, 0.5, 1.2, 0.4]
q = [[a[i] + k / 10 * (b[i] - a[i]) for i in range(6)] for k in range(11)]
json.dump({"name": "cli egm", "q": q, "t": [k / 10 for k in range(11)], "control": "velocity_reference",
           "velocity_reference": {"time_constant_s": 0.004, "bound_rad_s": 0.3}}, open(sys.argv[1], "w"))
PY
"$optrack" optimise --problem "$tmp/problem.json" --out "$tmp/result.json" > /dev/null

# The port `optrack $2` printed in file $1 once it bound it (process $3), or "" if it ended first.
listened_port() {
  local port=""
  for _ in $(seq 1 3000); do
    port=$(sed -n "s/^optrack $2: listening for EGM on 127.0.0.1:\([0-9]*\)\$/\1/p" "$1")
    [ -n "$port" ] && break
    kill -0 "$3" 2>/dev/null || break
    sleep 0.01
  done
  echo "$port"
}

# Starts `optrack egm-peer $3` against the port `optrack $1` (process $2) printed in
# $tmp/$1.err, sends the process signal $4 once the peer runs (optional), waits for that
# process, stops the peer (its figures in $tmp/peer.json); the process's exit status in $rc.
with_peer() {
  local port
  port=$(listened_port "$tmp/$1.err" "$1" "$2")  # printed first
  [ -n "$port" ] || { echo "FAIL: $1 printed no port"; cat "$tmp/$1.err"; exit 1; }
  # shellcheck disable=SC2086
  "$optrack" egm-peer --port "$port" $3 > "$tmp/peer.json" 2> "$tmp/peer.err" &
  peer=$!
  [ -n "${4:-}" ] && kill "-$4" "$2"
  set +e
  wait "$2"; rc=$?
  set -e
  kill -TERM "$peer"
  wait "$peer" || { echo "FAIL: egm-peer exit $?"; cat "$tmp/peer.err"; exit 1; }
  peer=""
}

# Runs `optrack track --egm 127.0.0.1:0` and a peer told the port track printed; $1 = peer options,
# $2 = a signal sent to track once the peer runs (optional).
session() {
  # The real-time controller on a loaded machine: the path supervision's bound raised with the
  # slack (the test is about the commands; the supervision has its own tests in egm_tracking_test).
  "$optrack" track --plan "$tmp/result.json" --egm 127.0.0.1:0 --egm-slack-s 0.2 --egm-connect-timeout-s 30 --max-deviation-m 0.02 \
    > "$tmp/track.json" 2> "$tmp/track.err" &
  with_peer track $! "--plan $tmp/result.json $1" "${2:-}"
  track_rc=$rc
}

session ""
"$python" - "$tmp/track.json" "$tmp/peer.json" "$track_rc" <<'PY'
import json, sys
t = json.load(open(sys.argv[1])); p = json.load(open(sys.argv[2])); rc = int(sys.argv[3])
fails = []
def check(what, ok):
    if not ok: fails.append(what)
check("track exit 0 (got %d)" % rc, rc == 0)
check("reached the end", t.get("reached_end") is True)
check("an egm member", isinstance(t.get("egm"), dict))
e = t.get("egm", {})
check("no fault", e.get("fault") is None)
check("messages accepted", e.get("accepted", 0) > 100)
check("no command clipped", e.get("clipped_commands") == 0)
check("the peer applied the commands", p["commands_applied"] > 100)
check("nothing past a velocity limit reached the controller", p["max_speed_ratio"] <= 1.0)
check("the controller holds zero speed at the end", max(abs(v) for v in p["final_qd_rad_s"]) < 0.02)
for f in fails: print("FAIL:", f)
print(json.dumps({"traverse_time_s": t.get("traverse_time_s"), "egm": e}))
sys.exit(1 if fails else 0)
PY

session "--motors off"
[ "$track_rc" -eq 2 ] || { echo "FAIL: motors off: track exit $track_rc, expected 2"; exit 1; }
grep -q "motors are off" "$tmp/track.json" || { echo "FAIL: the refusal does not name the motors"; cat "$tmp/track.json"; exit 1; }
"$python" -c "import json,sys; p=json.load(open(sys.argv[1])); sys.exit(0 if p['max_speed_ratio']==0 else 1)" "$tmp/peer.json" \
  || { echo "FAIL: a refused session sent a non-zero speed"; exit 1; }
# Ctrl-C is an e-stop (docs/egm.md §5): the figures are still written, the controller holds.
session "" INT
[ "$track_rc" -eq 3 ] || { echo "FAIL: SIGINT: track exit $track_rc, expected 3"; cat "$tmp/track.err"; exit 1; }
"$python" - "$tmp/track.json" "$tmp/peer.json" <<'PY' || exit 1
import json, sys
t = json.load(open(sys.argv[1])); p = json.load(open(sys.argv[2]))
fails = []
if t.get("status") != "estopped": fails.append("status %r, expected estopped" % t.get("status"))
if not str(t.get("message", "")).startswith("SIGINT"): fails.append("message %r does not name SIGINT" % t.get("message"))
if p["max_speed_ratio"] > 1.0: fails.append("a speed past a limit reached the controller")
if max(abs(v) for v in p["final_qd_rad_s"]) >= 0.02: fails.append("the controller was left moving")
for f in fails: print("FAIL: SIGINT:", f)
sys.exit(1 if fails else 0)
PY

# identify --egm against egm-peer --bar (docs/egm.md §10): the force loop over UDP, the JR3's
# wrench in measuredForce; the path is the in-process identification's within 1 mrad.
"$optrack" identify --bar preset:straight --seed 3 --out "$tmp/path_local.json" > /dev/null
"$optrack" identify --bar preset:straight --seed 3 --out "$tmp/path_egm.json" --egm 127.0.0.1:0 --egm-slack-s 0.5 \
  --egm-connect-timeout-s 30 > "$tmp/identify.json" 2> "$tmp/identify.err" &
with_peer identify $! "--bar preset:straight --sensor-seed 3 --lockstep --lockstep-timeout-s 5"
ident_rc=$rc
"$python" - "$tmp/identify.json" "$tmp/peer.json" "$ident_rc" "$tmp/path_local.json" "$tmp/path_egm.json" <<'PY'
import json, sys
i = json.load(open(sys.argv[1])); p = json.load(open(sys.argv[2])); rc = int(sys.argv[3])
fails = []
def check(what, ok):
    if not ok: fails.append(what)
check("identify exit 0 (got %d)" % rc, rc == 0)
check("completed", i.get("status") == "completed")
e = i.get("egm", {})
check("no fault", e.get("fault") is None)
check("no command clipped", e.get("clipped_commands") == 0)
check("nothing past a velocity limit reached the controller", p["max_speed_ratio"] <= 1.0)
if rc == 0:
    a = json.load(open(sys.argv[4]))["q"]; b = json.load(open(sys.argv[5]))["q"]
    check("as many path samples", len(a) == len(b))
    dq = max(abs(x - y) for ra, rb in zip(a, b) for x, y in zip(ra, rb))
    check("path within 1 mrad of the in-process one (%.3g)" % dq, dq <= 1e-3)
for f in fails: print("FAIL:", f)
sys.exit(1 if fails else 0)
PY
echo "cli_egm: ok"
