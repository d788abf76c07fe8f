#!/usr/bin/env bash
# `optrack identify-servo` end to end (issue P12 item 1): it runs the experiments on the
# simulated IRB140 in velocity-reference mode, exits 0, prints one JSON summary with six
# joints, and writes a model file in the documented form (docs/velocity-reference.md §2) whose
# every joint has M_s > 0, D > 0 and a time constant near the servo's; bad input exits 2.
# usage: cli_identify_servo.sh OPTRACK PYTHON3
set -euo pipefail
optrack=$1 python=$2
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$optrack" identify-servo --out "$tmp/model.json" > "$tmp/summary.json"
"$python" - "$tmp/summary.json" "$tmp/model.json" <<'PY'
import json, sys
summary = json.load(open(sys.argv[1]))
model = json.load(open(sys.argv[2]))
fails = []
def check(what, ok):
    if not ok:
        fails.append(what)
check("summary has 6 joints", len(summary["joints"]) == 6)
check("summary period 0.004", summary["period_s"] == 0.004)
check("format", model["format"] == "optrack-velocity-servo-model/1")
check("control", model["control"] == "velocity_reference")
check("period", model["period_s"] == 0.004)
check("6 joints", len(model["joints"]) == 6)
for j in model["joints"]:
    check(j["name"] + " M_s > 0", j["M_s"] > 0)
    check(j["name"] + " D > 0", j["D"] > 0)
    check(j["name"] + " time constant within 10 % of 4 ms", abs(j["time_constant_s"] - 0.004) < 0.0004)
check("5 table configurations", len(model["configurations"]) == 5)
check("inertia-scaled model per joint", len(model["inertia_scaled"]["joints"]) == 6)
for c in model["configurations"]:
    check("table row has 6 q and 6 models", len(c["q_rad"]) == 6 and len(c["joints"]) == 6)
for f in model["fit"]["joints"]:
    for where in ("prediction_rms_table_configurations", "prediction_rms_held_out_configuration"):
        for key in ("constant_rad_s", "table_rad_s", "inertia_scaled_rad_s", "qd_rms_rad_s"):
            check(f["name"] + " " + where + " " + key, f[where][key] >= 0)
        # The constant model predicts held-out q-dot within 5 % of its rms (a first-order servo).
        check(f["name"] + " " + where + " constant within 5 %", f[where]["constant_rad_s"] < 0.05 * f[where]["qd_rms_rad_s"])
    check(f["name"] + " fit ok", f["constant"]["status"] == "ok")
for f in fails:
    print("FAIL:", f)
sys.exit(1 if fails else 0)
PY
set +e
"$optrack" identify-servo --time-constant-s 5 > /dev/null 2>&1; rc=$?
set -e
[ "$rc" -eq 2 ] || { echo "FAIL: --time-constant-s 5 exits $rc, not 2"; exit 1; }
# A failed fit (an amplitude too small to excite anything) writes no model file: its M = 0
# would be an impossible model (outside check #18).
failed=$(mktemp -u)
set +e
"$optrack" identify-servo --amplitude-rad-s 1e-300 --out "$failed" > /dev/null 2>&1; rc=$?
set -e
[ "$rc" -eq 3 ] || { echo "FAIL: a failed fit exits $rc, not 3"; exit 1; }
[ ! -e "$failed" ] || { rm -f "$failed"; echo "FAIL: a failed fit wrote $failed"; exit 1; }
echo "cli identify-servo: all passed"
