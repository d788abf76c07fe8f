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
for cmd in optimise identify identify-servo track pipeline; do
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
set +e
"$optrack" > /dev/null 2>&1; rc=$?
set -e
check "optrack without a command exits 2 (got $rc)" '[ "$rc" -eq 2 ]'
check "optrack-solver --help" '"$solver" --help | grep -q "^usage: optrack-solver"'
check "optrackd --help" '"$optrackd" --help | grep -qi "usage"'
[ "$fails" -eq 0 ] || { echo "$fails failed"; exit 1; }
echo "cli help: all passed"
