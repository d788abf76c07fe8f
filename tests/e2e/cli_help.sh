#!/usr/bin/env bash
# Help of the command-line tools: `optrack --help` names every command and points at
# `optrack CMD --help`; every command's help answers with exit 0 and shows defaults; an
# unknown option is refused (exit 2) naming the help; `optrack-solver --help` and
# `optrackd --help` answer.
# usage: cli_help.sh OPTRACK OPTRACK_SOLVER OPTRACKD
set -euo pipefail
optrack=$1 solver=$2 optrackd=$3
fails=0
check() { if eval "$2"; then :; else echo "FAIL: $1"; fails=$((fails + 1)); fi; }

top=$("$optrack" --help)
for cmd in optimise identify identify-servo track pipeline egm-peer; do
  check "optrack --help names $cmd" 'grep -qE "^  $cmd " <<< "$top"'
  help=$("$optrack" "$cmd" --help) || { echo "FAIL: optrack $cmd --help exit $?"; fails=$((fails + 1)); }
  check "optrack $cmd --help starts with its usage" 'head -1 <<< "$help" | grep -q "^usage: optrack $cmd"'
  check "optrack $cmd --help shows defaults" 'grep -q "(default: " <<< "$help"'
  set +e
  err=$("$optrack" "$cmd" --no-such-option 1 2>&1 >/dev/null); rc=$?
  set -e
  check "optrack $cmd --no-such-option exits 2 (got $rc)" '[ "$rc" -eq 2 ]'
  check "optrack $cmd --no-such-option names the help" 'grep -q "optrack $cmd --help" <<< "$err"'
done
check "optrack --help points at CMD --help" 'grep -q "optrack COMMAND --help" <<< "$top"'
# Settings outside the API's ranges are refused before anything runs (exit 2, naming the flag):
# a 0.5 s period or a 1e6 kg payload ran and "reached the end" (outside check #15), and a
# 0.07 m/s slide lost the bar. The pipeline's tracking settings have the same ranges.
for bad in "track --plan /nonexistent.json --period-s 0.5:--period-s" \
           "track --plan /nonexistent.json --period-s 0.0015:--period-s" \
           "track --plan /nonexistent.json --payload-kg 1e6:--payload-kg" \
           "track --plan /nonexistent.json --inertia-error 9:--inertia-error" \
           "track --plan /nonexistent.json --servo-time-constant-error 6:--servo-time-constant-error" \
           "pipeline --payload-kg 30:--payload-kg" \
           "pipeline --inertia-error -0.95:--inertia-error" \
           "pipeline --control velocity-reference --servo-time-constant-error -0.95:--servo-time-constant-error" \
           "identify --speed-m-s 0.07:--speed-m-s" \
           "identify --seed 2000000001:--seed" \
           "identify-servo --seed 99999999999999999999999:--seed" \
           "identify-servo --time-constant-s 0.05:--time-constant-s"; do
  args=${bad%%:*} flag=${bad##*:}
  set +e
  # shellcheck disable=SC2086
  err=$("$optrack" $args 2>&1 >/dev/null); rc=$?
  set -e
  check "optrack $args exits 2 (got $rc)" '[ "$rc" -eq 2 ]'
  check "optrack $args names $flag" 'grep -q -- "$flag" <<< "$err"'
done
# An unknown option is named as such wherever it stands, even with no value after it (outside
# check: "--bogus needs a value").
set +e
err=$("$optrack" optimise --problem /nonexistent.json --bogus 2>&1 >/dev/null); rc=$?
set -e
check "optrack optimise ... --bogus exits 2 (got $rc)" '[ "$rc" -eq 2 ]'
check "optrack optimise ... --bogus is an unknown option" 'grep -q -- "unknown option --bogus" <<< "$err"'
check "optrack optimise ... --bogus is not a missing value" '! grep -q "needs a value" <<< "$err"'
# Misspelt safety settings of a session are refused before the plan is read, not ignored
# (outside check oc14: the API's "max_deviation" ran without supervision).
for typo in max-deviation torque-reserve max-deviation_m; do
  set +e
  err=$("$optrack" track --plan /nonexistent.json --$typo 0.001 2>&1 >/dev/null); rc=$?
  set -e
  check "optrack track --$typo exits 2 (got $rc)" '[ "$rc" -eq 2 ]'
  check "optrack track --$typo is an unknown option" 'grep -q -- "unknown option --$typo" <<< "$err"'
done
# A range refused is the range the help gives, in the same numbers.
set +e
err=$("$optrack" identify --speed-m-s 0.5 2>&1 >/dev/null)
set -e
check "identify --speed-m-s 0.5 gives the help's range" 'grep -qF -- "--speed-m-s: must be a number in [0.01, 0.05]" <<< "$err"'
check "identify --help gives that range" '"$optrack" identify --help | grep -qF "in [0.01, 0.05]"'
# Every exit status a command can end with is in its help: optimise's unwritable --out is 1.
check "optrack optimise --help documents exit status 1" '"$optrack" optimise --help | grep -q "1 an output file"'
set +e
out=$("$optrack" optimise --problem "$(dirname "$0")/../../reference/R2.json" --out /nonexistent/x.json 2>/dev/null); rc=$?
set -e
check "optrack optimise --out /nonexistent/x.json exits 1 (got $rc)" '[ "$rc" -eq 1 ]'
check "optrack optimise --out /nonexistent/x.json printed the summary first" 'grep -q "traverse_time_s" <<< "$out"'
set +e
"$optrack" > /dev/null 2>&1; rc=$?
set -e
check "optrack without a command exits 2 (got $rc)" '[ "$rc" -eq 2 ]'
check "optrack-solver --help" '"$solver" --help | grep -q "^usage: optrack-solver"'
check "optrackd --help" '"$optrackd" --help | grep -qi "usage"'
[ "$fails" -eq 0 ] || { echo "$fails failed"; exit 1; }
echo "cli help: all passed"
