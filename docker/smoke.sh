#!/usr/bin/env bash
# Container smoke test: builds the image, runs it read-only as non-root with a data volume,
# checks /readyz, runs real optimisations (one in-process, one in a solver child), restarts
# the container and finds the data again, stops it with SIGTERM within 5 s, and reports the
# image size. The build stage is labelled and removed afterwards (it is a 1.1 GB image).
#
#   docker/smoke.sh [--engine podman|docker] [--base IMAGE] [--keep]
#
# --engine: default docker if `docker info` answers, else podman (as root, with runc and
#           explicit ulimits: see docker/README.md).
# --base:   the Debian bookworm base image; default: localhost/bookworm-base:debootstrap or
#           localhost/optrack-fresh-check:bookworm-minbase if present (built from debootstrap,
#           no registry), else debian:bookworm-slim.
# --keep:   keep the image (the container and volume are always removed).
set -euo pipefail

engine=auto base="" keep=0
while [ $# -gt 0 ]; do
  case $1 in
    --engine) engine=$2; shift 2 ;;
    --base) base=$2; shift 2 ;;
    --keep) keep=1; shift ;;
    -h|--help) sed -n '2,15p' "$0"; exit 0 ;;
    *) echo "smoke: unknown option $1" >&2; exit 2 ;;
  esac
done
root=$(cd "$(dirname "$0")/.." && pwd)
if [ "$engine" = auto ]; then
  if command -v docker >/dev/null && timeout 20 docker info >/dev/null 2>&1; then engine=docker
  else engine=podman; fi
fi
work=$(mktemp -d /tmp/optrack-smoke.XXXXXX)
# shellcheck source=scripts/podman-conf.sh
. "$root/scripts/podman-conf.sh"
if [ "$engine" = podman ]; then podman_conf "$work/containers.conf"; fi
eng() { "$engine" "$@"; }
if [ -z "$base" ]; then
  base=debian:bookworm-slim
  for candidate in localhost/bookworm-base:debootstrap localhost/optrack-fresh-check:bookworm-minbase; do
    if eng image inspect "$candidate" >/dev/null 2>&1; then base=$candidate; break; fi
  done
fi
image=localhost/optrack:smoke name=optrack-smoke volume=optrack-smoke-data
port=$((20000 + RANDOM % 20000))
token=$(head -c 24 /dev/urandom | base64 | tr -d '/+=')
failures=0
pass() { echo "PASS  $*"; }
fail() { echo "FAIL  $*"; failures=$((failures + 1)); }
cleanup() {
  eng rm -f "$name" >/dev/null 2>&1 || true
  eng volume rm -f "$volume" >/dev/null 2>&1 || true
  [ "$keep" -eq 1 ] || eng rmi -f "$image" >/dev/null 2>&1 || true
  rm -rf "$work"
}
trap cleanup EXIT
api() {  # api METHOD PATH [JSON]: prints the body; the status goes to $work/status
  local args=(-sS -o "$work/body" -w '%{http_code}' -X "$1" -H "Authorization: Bearer $token")
  [ $# -ge 3 ] && args+=(-H 'Content-Type: application/json' --data-binary "$3")
  curl "${args[@]}" "http://127.0.0.1:$port$2" > "$work/status" || echo 000 > "$work/status"
  cat "$work/body" 2>/dev/null || true
}
wait_ready() {
  local deadline=$((SECONDS + 60))
  while [ $SECONDS -lt $deadline ]; do
    curl -fsS "http://127.0.0.1:$port/readyz" >/dev/null 2>&1 && return 0
    sleep 0.5
  done
  return 1
}
wait_job() {  # wait_job ID: prints the finished job
  local j i
  for i in $(seq 1 30); do
    j=$(api GET "/v1/jobs/$1?wait=10")
    if [ "$(jq -r .done <<<"$j")" = true ]; then echo "$j"; return 0; fi
  done
  echo "$j"
}

echo "smoke: $engine, base $base"
t0=$SECONDS
build=(build -f "$root/docker/Dockerfile" -t "$image" --build-arg "BASE=$base")
[ "$engine" = podman ] && build+=(--network=host --format docker)
if eng "${build[@]}" "$root" > "$work/build.log" 2>&1; then
  pass "image built in $((SECONDS - t0)) s"
else
  tail -30 "$work/build.log"; fail "image build"; exit 1
fi
# The build stage carries the label optrack.stage=build: remove what is left of it.
eng image prune -f --filter label=optrack.stage=build >/dev/null 2>&1 || true
size=$(eng image inspect "$image" --format '{{.Size}}')
leftover=$(eng images --filter label=optrack.stage=build -q | wc -l)
echo "      image size $((size / 1000000)) MB; build-stage images left: $leftover"

run=(run -d --name "$name" --init -p "127.0.0.1:$port:8080" -e "OPTRACK_API_TOKEN=$token"
     -v "$volume:/var/lib/optrack" --read-only --cap-drop=ALL --security-opt=no-new-privileges
     "$image")
# (podman without systemd logs that it cannot time the HEALTHCHECK; the check runs on demand)
eng "${run[@]}" >/dev/null 2>>"$work/engine.log"
if wait_ready; then pass "/readyz answers"; else fail "/readyz"; eng logs "$name" | tail -20; exit 1; fi
user=$(eng exec "$name" id -u)
[ "$user" = 10001 ] && pass "runs as uid 10001 (non-root)" || fail "runs as uid $user"
if eng exec "$name" sh -c 'touch /usr/local/bin/x' 2>/dev/null; then fail "root file system writable"
else pass "root file system read-only"; fi
curl -sS -o /dev/null -w '%{http_code}' "http://127.0.0.1:$port/v1/jobs" > "$work/status"
[ "$(cat "$work/status")" = 401 ] && pass "the API needs the token" || fail "API without token: $(cat "$work/status")"

problem='{"name": "smoke", "q": [[0, 0], [0.1, 0.2], [0.3, 0.5], [0.6, 0.7], [1.0, 0.8]],
          "model": {"inertia": [[1.0, 0.1], [0.1, 0.5]]},
          "limits": {"torque_min": [-2, -1], "torque_max": [2, 1.5]}}'
weighted=$(jq -c '. + {"options": {"derivative_weight": 0.001}}' <<<"$problem")
ids=()
for body in "$problem" "$weighted"; do
  id=$(api POST /v1/optimisations "$body" | jq -r .id)
  job=$(wait_job "$id")
  state=$(jq -r .state <<<"$job") t=$(jq -r .summary.traverse_time_s <<<"$job")
  method=$(jq -r .summary.method <<<"$job")
  if [ "$state" = succeeded ]; then pass "optimisation ($method) succeeded, T = $t s"; ids+=("$id")
  else fail "optimisation: $job"; fi
done

eng restart -t 5 "$name" >/dev/null 2>>"$work/engine.log"
if wait_ready; then pass "restarted"; else fail "restart"; fi
for id in "${ids[@]}"; do
  [ "$(api GET "/v1/jobs/$id" | jq -r .state)" = succeeded ] && pass "job $id kept across the restart" \
    || fail "job $id lost across the restart"
done

t1=$(date +%s.%N)
eng stop -t 10 "$name" >/dev/null 2>>"$work/engine.log"
t2=$(date +%s.%N)
code=$(eng inspect "$name" --format '{{.State.ExitCode}}')
stop_s=$(awk -v a="$t1" -v b="$t2" 'BEGIN { printf "%.2f", b - a }')
if [ "$code" = 0 ] && awk -v s="$stop_s" 'BEGIN { exit !(s < 5) }'; then
  pass "SIGTERM: exit 0 in $stop_s s"
else
  fail "SIGTERM: exit $code after $stop_s s"
fi
echo "smoke: $failures failure(s); image $((size / 1000000)) MB; $((SECONDS - t0)) s in all"
[ "$failures" -eq 0 ]
