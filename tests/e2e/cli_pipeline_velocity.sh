#!/usr/bin/env bash
# `optrack pipeline --control velocity-reference --json` end to end (issue P12 items 3-4): the
# paper's path planned and tracked in the paper's control signal. It exits 0, prints one JSON
# object with the documented keys (docs/velocity-reference.md §6), U is fitted so that the pure
# optimum is 6.30 s, the weighted plan is slower than the pure one, the run reaches the end
# and every velocity reference it sent was within its bound; a bad --control exits 2.
# usage: cli_pipeline_velocity.sh OPTRACK PYTHON3
set -euo pipefail
optrack=$1 python=$2
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$optrack" pipeline --control velocity-reference --json --out "$tmp/out" > "$tmp/figures.json"
"$python" - "$tmp/figures.json" <<'PY'
import json, sys
lines = open(sys.argv[1]).read().strip().splitlines()
fails = []
def check(what, ok):
    if not ok:
        fails.append(what)
check("one line of JSON", len(lines) == 1)
f = json.loads(lines[0])
for key in ("pure_time_s", "weighted_time_s", "tracked_time_s", "plan_limit_share_per_joint",
            "plan_single_saturated_fraction", "control_violations", "reached_end", "max_deviation_m",
            "spline_deviation_rms_m", "tracking_deviation_rms_m"):
    check("key " + key, key in f)
check("control", f["control"] == "velocity_reference")
check("pure optimum fitted to 6.30 s", abs(f["pure_time_s"] - 6.30) < 1e-3)
check("U > 0", f["bound_rad_s"] > 0)
check("weighted slower than pure", f["weighted_time_s"] > f["pure_time_s"])
check("reached the end", f["reached_end"] is True)
check("no control violations", f["control_violations"] == 0)
check("tracked not faster than planned", f["tracked_time_s"] >= 0.99 * f["weighted_time_s"])
shares = f["plan_limit_share_per_joint"]
check("six shares in [0, 1]", len(shares) == 6 and all(0 <= s <= 1 for s in shares))
check("single share in [0, 1]", 0 <= f["plan_single_saturated_fraction"] <= 1)
check("spline deviation measured, below 0.1 mm", isinstance(f["spline_deviation_rms_m"], float) and 0 <= f["spline_deviation_rms_m"] < 1e-4)
check("tracking deviation measured", isinstance(f["tracking_deviation_rms_m"], float) and f["tracking_deviation_rms_m"] >= 0)
if fails:
    print("FAILED:", "; ".join(fails), "\n", json.dumps(f, indent=1))
    sys.exit(1)
print("ok:", json.dumps(f))
PY
set +e
"$optrack" pipeline --control voltage --out "$tmp/bad" > /dev/null 2>&1
rc=$?
set -e
[ "$rc" -eq 2 ] || { echo "--control voltage exited $rc, expected 2"; exit 1; }
echo "cli_pipeline_velocity ok"
