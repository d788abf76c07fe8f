#!/usr/bin/env bash
# Fresh-machine check: the README's two commands, run as a new user would run them, on a
# minimal Debian 12 (bookworm) in a container, from a clone of this checkout's committed HEAD.
# Not part of .ci/run (it takes tens of minutes). See --help.
set -euo pipefail

usage() {
  cat <<'EOF'
usage: scripts/fresh-check.sh [options]

Checks that a fresh Debian 12 machine gets from `git clone` to a working optrack with the
README's commands alone. As root (it re-runs itself with sudo otherwise):

  1. host-packages  installs what the check needs on this machine with apt, if missing:
                    debootstrap, and podman + runc (unless a Docker engine answers `docker info`)
  2. rootfs         builds a minimal bookworm root file system (debootstrap --variant=minbase)
                    from the Debian mirror this machine's apt is configured with (read at run
                    time with `apt-get indextargets`, i.e. from /etc/apt/sources.list and
                    /etc/apt/sources.list.d/*.list / *.sources) and imports it as the image
                    localhost/optrack-fresh-check:bookworm-minbase; cached between runs
  3. container      starts a container from it: the repository's git directory mounted
                    read-only at /src.git, the log folder at /fresh-check, nothing else
  4. apt            points the container's apt at the same mirror(s), installs git
  5. clone          git clone /src.git ~/optrack, at this checkout's committed HEAD
                    (uncommitted changes are not included; nothing exists beside the clone)
  6. server         scripts/run-server.sh in the background (installs packages, builds,
                    serves 127.0.0.1:8080 inside the container); waits for GET /readyz
  7. quickstart     the shell block(s) under the README's "Quick start" heading, taken from
                    the clone's README.md and run with bash -e in the clone
  8. server-stop    SIGTERM to the server; it must exit 0
  9. tests          scripts/run-tests.sh in the clone

Prints PASS/FAIL and the wall time of each step, keeps each step's log in the log folder,
exits 0 only when every step that ran passed. A failed server start skips the quick start;
the tests still run (their result is worth having).

options:
  --rebuild               rebuild the root file system and the image (default: reuse the cache)
  --skip-server           skip steps 6-8 (quicker iterations)
  --skip-tests            skip step 9 (quicker iterations)
  --keep                  keep the container afterwards (prints how to enter it)
  --engine podman|docker  default: docker if `docker info` answers, else podman (runtime runc)
  --mirror URL            Debian mirror for debootstrap and the container's apt
                          (default: the one this machine's apt uses for bookworm)
  --cache DIR             root file system cache (default /var/tmp/optrack-fresh-check,
                          or $FRESH_CHECK_CACHE)
  --logs DIR              log folder (default build/fresh-check/<date-time>; build/fresh-check/latest
                          points at the newest)
  --server-timeout SEC    deadline for step 6, install + build + /readyz (default 3600)
  --quickstart-timeout SEC  deadline for step 7 (default 1800)
  --tests-timeout SEC     deadline for step 9 (default 7200)
  -h, --help              this text
EOF
}

repo=$(cd "$(dirname "$0")/.." && pwd)
cache=${FRESH_CHECK_CACHE:-/var/tmp/optrack-fresh-check}
logs=""
engine=auto
mirror=""
rebuild=0 skip_server=0 skip_tests=0 keep=0
server_timeout=3600 quickstart_timeout=1800 tests_timeout=7200
image=localhost/optrack-fresh-check:bookworm-minbase
suite=bookworm

need_arg() {
  if [ $# -lt 2 ] || [ -z "$2" ]; then echo "fresh-check: $1 needs a value" >&2; exit 2; fi
}
args=("$@")
while [ $# -gt 0 ]; do
  case $1 in
    -h|--help) usage; exit 0;;
    --rebuild) rebuild=1;;
    --skip-server) skip_server=1;;
    --skip-tests) skip_tests=1;;
    --keep) keep=1;;
    --engine) need_arg "$@"; engine=$2; shift;;
    --mirror) need_arg "$@"; mirror=$2; shift;;
    --cache) need_arg "$@"; cache=$2; shift;;
    --logs) need_arg "$@"; logs=$2; shift;;
    --server-timeout) need_arg "$@"; server_timeout=$2; shift;;
    --quickstart-timeout) need_arg "$@"; quickstart_timeout=$2; shift;;
    --tests-timeout) need_arg "$@"; tests_timeout=$2; shift;;
    *) echo "fresh-check: unknown option $1 (see --help)" >&2; exit 2;;
  esac
  shift
done
case $engine in auto|podman|docker) ;; *) echo "fresh-check: --engine podman|docker" >&2; exit 2;; esac

if [ "$(id -u)" -ne 0 ]; then
  echo "fresh-check: needs root (debootstrap, rootful containers); re-running with sudo" >&2
  exec sudo -- "$0" "${args[@]}"
fi

# The commit under test: this checkout's HEAD, fixed now (others may commit meanwhile).
git_dir=$(git -C "$repo" rev-parse --path-format=absolute --git-common-dir)
commit=$(git -C "$repo" rev-parse HEAD)
branch=$(git -C "$repo" symbolic-ref -q --short HEAD || true)

stamp=$(date +%Y%m%d-%H%M%S)
if [ -z "$logs" ]; then
  logs=$repo/build/fresh-check/$stamp
  mkdir -p "$logs"
  ln -sfn "$stamp" "$repo/build/fresh-check/latest"
fi
mkdir -p "$logs" "$cache"
logs=$(cd "$logs" && pwd)
name=optrack-fresh-check-$$

# --- the mirror(s) this machine's apt is configured with -------------------------------------
# apt-get indextargets lists what apt reads from sources.list, sources.list.d/*.list and
# *.sources (one-line and deb822 formats alike). Debian's own entries only: suites bookworm,
# bookworm-updates, bookworm-security (by code name once apt has the Release file, so an entry
# written as "stable" counts too), origin Debian when known. Unknown fields stay "$(FIELD)".
debian_sources() {
  # shellcheck disable=SC2016  # $(FIELD) is apt's format syntax, not the shell's
  apt-get indextargets --format '$(REPO_URI) $(RELEASE) $(COMPONENT) $(ORIGIN) $(CODENAME)' \
      'Created-By: Packages' 2>/dev/null |
    awk -v s="$suite" '{ name = ($5 == "$(CODENAME)" || $5 == "") ? $2 : $5 }
                       (name == s || name == s "-updates" || name == s "-security") &&
                       ($4 == "Debian" || $4 == "$(ORIGIN)") { print "deb", $1, name, $3 }' |
    sort -u
}
if [ -n "$mirror" ]; then
  sources_list=$(printf 'deb %s %s main\ndeb %s %s-updates main\n' "$mirror" "$suite" "$mirror" "$suite")
else
  sources_list=$(debian_sources)
  mirror=$(awk -v s="$suite" '$3 == s { print $2; exit }' <<< "$sources_list")
fi
if [ -z "$mirror" ]; then
  echo "fresh-check: no Debian $suite mirror in this machine's apt sources; give one with --mirror URL" >&2
  exit 2
fi
apt_proxy=""
eval "$(apt-config shell apt_proxy Acquire::http::Proxy 2>/dev/null || true)"

# --- engine ------------------------------------------------------------------------------------
if [ "$engine" = auto ]; then
  if command -v docker >/dev/null && timeout 20 docker info >/dev/null 2>&1; then engine=docker
  else engine=podman; fi
fi
# shellcheck source=scripts/podman-conf.sh
. "$repo/scripts/podman-conf.sh"
if [ "$engine" = podman ]; then podman_conf "$cache/containers.conf"; fi
eng() { "$engine" "$@"; }

# --- step runner -------------------------------------------------------------------------------
declare -a step_names=() step_results=() step_times=() step_notes=()
failed=0
n=0
fmt_time() { awk -v t="$1" 'BEGIN { printf "%d:%05.2f", int(t / 60), t - 60 * int(t / 60) }'; }
note() { printf '%s' "$*" > "$logs/.note"; }   # one line shown next to the step's result
steplog() { printf '%s/%02d-%s.log' "$logs" "$n" "$sname"; }   # the running step's log
# step NAME DESCRIPTION FUNCTION: runs FUNCTION with errexit in a subshell, output to the
# log; sets $last to PASS or FAIL. Always returns 0: called in an if/||/&& context, bash would
# ignore errexit inside FUNCTION too.
last=""
step() {
  local desc=$2 fn=$3 log rc t0 dt res
  sname=$1
  n=$((n + 1))
  log=$(steplog)
  rm -f "$logs/.note"
  printf '==> %-13s %s\n' "$sname" "$desc"
  t0=$EPOCHREALTIME
  set +e
  ( set -e; "$fn" ) > "$log" 2>&1 < /dev/null &
  wait $!
  rc=$?
  set -e
  dt=$(awk -v a="$t0" -v b="$EPOCHREALTIME" 'BEGIN { print b - a }')
  if [ "$rc" -eq 0 ]; then res=PASS; else res=FAIL; failed=1; fi
  local nt=""; [ -f "$logs/.note" ] && nt=$(cat "$logs/.note")
  if [ "$res" = FAIL ] && [ -z "$nt" ]; then nt=$(grep -v '^\s*$' "$log" | tail -n1 | cut -c1-100 || true); fi
  step_names+=("$sname"); step_results+=("$res"); step_times+=("$(fmt_time "$dt")"); step_notes+=("$nt")
  printf '    %s  %s  %s  (log: %s)\n' "$res" "$(fmt_time "$dt")" "$nt" "$log"
  if [ "$res" = FAIL ]; then
    echo "    --- last lines of $log:"
    tail -n 40 "$log" | sed 's/^/    | /'
  fi
  last=$res
}
skip() {
  step_names+=("$1"); step_results+=("SKIP"); step_times+=("-"); step_notes+=("$2")
  printf '==> %-13s SKIP  %s\n' "$1" "$2"
}
summary() {
  {
    echo
    echo "fresh-check summary: commit ${commit:0:12}${branch:+ ($branch)}, engine $engine, mirror $mirror"
    local i
    for i in "${!step_names[@]}"; do
      printf '  %-4s  %-13s %9s  %s\n' "${step_results[$i]}" "${step_names[$i]}" "${step_times[$i]}" "${step_notes[$i]}"
    done
    printf '  total wall time %s\n' "$(fmt_time $((SECONDS)))"
    if [ "$failed" -eq 0 ]; then echo "  RESULT: PASS"; else echo "  RESULT: FAIL"; fi
    echo "  logs: $logs"
  } | tee "$logs/summary.txt"
}
cleanup() {
  if [ "$keep" -eq 1 ]; then
    if eng inspect "$name" >/dev/null 2>&1; then
      echo "fresh-check: container kept: $engine exec -it -w /root/optrack $name bash   (remove: $engine rm -f $name)"
    fi
  else
    eng rm -f "$name" >/dev/null 2>&1 || true
  fi
}
trap cleanup EXIT

# --- steps -------------------------------------------------------------------------------------
host_packages() {
  local want=(debootstrap) missing=() p
  [ "$engine" = podman ] && want+=(podman runc)
  [[ $mirror == https:* ]] && want+=(ca-certificates)
  for p in "${want[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
  done
  if [ ${#missing[@]} -eq 0 ]; then note "already installed: ${want[*]}"; return 0; fi
  export DEBIAN_FRONTEND=noninteractive
  apt-get update
  apt-get install -y --no-install-recommends "${missing[@]}"
  note "installed ${missing[*]}"
}

image_exists() { eng image inspect "$image" >/dev/null 2>&1; }
rootfs() {
  local tarball=$cache/$suite-minbase.tar
  if [ "$rebuild" -eq 1 ] || [ ! -s "$tarball" ]; then
    local dir=$cache/rootfs.new extra=()
    rm -rf "$dir"
    [[ $mirror == https:* ]] && extra+=(--include=ca-certificates)
    echo "debootstrap --variant=minbase ${extra[*]} $suite $dir $mirror"
    http_proxy=${apt_proxy:-${http_proxy:-}} \
      debootstrap --variant=minbase "${extra[@]}" "$suite" "$dir" "$mirror"
    tar -C "$dir" -cf "$tarball.new" .
    mv "$tarball.new" "$tarball"
    rm -rf "$dir"
    echo "$mirror" > "$tarball.mirror"
    eng rmi -f "$image" >/dev/null 2>&1 || true
    note "debootstrap: $(du -sh "$tarball" | cut -f1) tarball"
  else
    note "cached $tarball ($(date -r "$tarball" '+%F %R')); --rebuild to redo"
  fi
  if [ "$rebuild" -eq 1 ] || ! image_exists; then
    eng import "$tarball" "$image"
    note "$(cat "$logs/.note"); imported $image"
  fi
  eng image inspect "$image" --format '{{.Id}} {{.Size}}'
}

container() {
  # This machine reaches the npm registry through a TLS proxy whose CA is in its own CA
  # bundle, which its Node is told about (NODE_EXTRA_CA_CERTS). A fresh machine of this kind
  # has the same; the container gets that bundle the same way (read-only, outside /etc/ssl, so
  # the container's own ca-certificates package stays as Debian installs it).
  local ca=() host_ca=${NODE_EXTRA_CA_CERTS:-/etc/ssl/certs/ca-certificates.crt}
  if [ -r "$host_ca" ]; then
    ca=(-v "$host_ca:/etc/fresh-check-host-ca.crt:ro" -e NODE_EXTRA_CA_CERTS=/etc/fresh-check-host-ca.crt)
  fi
  eng run -d --name "$name" --hostname fresh-check --label optrack-fresh-check=1 \
    -v "$git_dir:/src.git:ro" -v "$logs:/fresh-check" "${ca[@]}" \
    "$image" bash -c 'trap "exit 0" TERM; while :; do sleep 3600 & wait $!; done'
  eng exec "$name" bash -c 'cat /etc/debian_version; ls -A / ; ls -A /root'
  note "$name from $image"
}

container_apt() {
  # The container's apt uses the same Debian mirror(s) as this machine's.
  eng exec -i -e "SOURCES=$sources_list" -e "PROXY=$apt_proxy" "$name" bash -es <<'SH'
printf '%s\n' "$SOURCES" > /etc/apt/sources.list
rm -f /etc/apt/sources.list.d/*
[ -z "$PROXY" ] || echo "Acquire::http::Proxy \"$PROXY\";" > /etc/apt/apt.conf.d/01proxy
echo "--- /etc/apt/sources.list"; cat /etc/apt/sources.list
export DEBIAN_FRONTEND=noninteractive
apt-get update --error-on=any
apt-get install -y --no-install-recommends git
git --version
SH
  note "$(wc -l <<< "$sources_list") apt source lines, git installed"
}

clone() {
  eng exec -i -e "COMMIT=$commit" -e "BRANCH=$branch" -w /root "$name" bash -es <<'SH'
git -c safe.directory='*' clone --no-local /src.git optrack
cd optrack
if [ "$(git rev-parse HEAD)" != "$COMMIT" ]; then
  if [ -n "$BRANCH" ]; then git checkout -q -B "$BRANCH" "$COMMIT"; else git checkout -q --detach "$COMMIT"; fi
fi
git log -1 --format='%H %s'
git status --short | wc -l
ls -A /root
SH
  note "$(git -C "$repo" log -1 --format='%h %s' "$commit" | cut -c1-60)"
}

# Plain GET inside the container, without relying on curl being installed yet.
ready() {
  eng exec "$name" bash -c 'exec 3<>/dev/tcp/127.0.0.1/8080 &&
    printf "GET /readyz HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n" >&3 &&
    head -n1 <&3 | grep -q " 200 "' 2>/dev/null
}
server() {
  rm -f "$logs/server.pid" "$logs/server.rc"
  local base out t0=$SECONDS t_build="" t_listen=""
  base=$(printf '%02d' "$n")-server.out
  out=$logs/$base
  eng exec -d -w /root/optrack "$name" bash -c \
    "scripts/run-server.sh > /fresh-check/$base 2>&1 & echo \$! > /fresh-check/server.pid; wait \$!; echo \$? > /fresh-check/server.rc"
  echo "scripts/run-server.sh started in ~/optrack; its output: $out"
  local deadline=$((SECONDS + server_timeout))
  until ready; do
    # Phases, for the timings: packages + configure until ninja's first line, then the build
    # until optrackd says it listens.
    [ -n "$t_build" ] || ! grep -qE '^(\[[0-9]+/[0-9]+\]|ninja: )' "$out" 2>/dev/null || t_build=$SECONDS
    [ -n "$t_listen" ] || ! grep -q '^listening on ' "$out" 2>/dev/null || t_listen=$SECONDS
    if [ -f "$logs/server.rc" ]; then
      echo "scripts/run-server.sh exited with $(cat "$logs/server.rc") before /readyz answered"
      tail -n 60 "$out"
      note "exited $(cat "$logs/server.rc") before ready (see $base)"; return 1
    fi
    if [ "$SECONDS" -ge "$deadline" ]; then
      echo "no ready /readyz after ${server_timeout}s"; tail -n 60 "$out"
      note "timeout after ${server_timeout}s (see $base)"; return 1
    fi
    sleep 2
  done
  tail -n 20 "$out"
  t_build=${t_build:-$SECONDS}; t_listen=${t_listen:-$SECONDS}
  note "ready on 127.0.0.1:8080; packages+configure $((t_build - t0)) s, build $((t_listen - t_build)) s (output: $base)"
}

# The ```sh / ```bash / ```shell blocks of the section whose heading says "Quick start", up to
# the next heading of the same or a higher level. Lines inside code blocks are never headings.
extract_quickstart() {
  awk '
    /^```/ {
      if (fence) { fence = 0; if (take) print ""; take = 0; next }
      fence = 1; lang = substr($0, 4); gsub(/[ \t].*/, "", lang)
      take = insec && (lang == "sh" || lang == "bash" || lang == "shell")
      if (take) printf "# --- README.md line %d\n", NR
      next
    }
    fence { if (take) print; next }
    /^#+[ \t]/ {
      level = index($0, " ") - 1
      if (insec && level <= seclevel) insec = 0
      if (!insec && tolower($0) ~ /quick[ -]?start/) { insec = 1; seclevel = level }
    }
  '
}
quickstart() {
  eng exec "$name" cat /root/optrack/README.md | extract_quickstart > "$logs/quickstart.sh"
  if ! grep -qv '^\(# --- README\|$\)' "$logs/quickstart.sh"; then
    echo "no shell block under a \"Quick start\" heading in README.md"; note "no quick-start block"; return 1
  fi
  echo "--- the README's quick start ($logs/quickstart.sh), run with bash -e in ~/optrack:"
  cat "$logs/quickstart.sh"
  echo "--- run"
  local rc=0 blocks
  blocks=$(grep -c '^# --- README' "$logs/quickstart.sh")
  timeout "$quickstart_timeout" "$engine" exec -w /root/optrack "$name" \
    bash -e -x /fresh-check/quickstart.sh || rc=$?
  if [ "$rc" -eq 0 ]; then note "$blocks block(s) from README.md"; return 0; fi
  local at
  at=$(grep '^+ ' "$(steplog)" | tail -n1 | cut -c3-90 || true)
  if [ "$rc" -eq 124 ]; then note "timeout after ${quickstart_timeout}s at: $at"
  else note "exit $rc at: $at"; fi
  return "$rc"
}

server_stop() {
  if [ -f "$logs/server.rc" ]; then
    echo "the server had already exited with $(cat "$logs/server.rc")"; note "already exited"; return 1
  fi
  # shellcheck disable=SC2016  # expanded inside the container
  eng exec "$name" bash -c 'kill -TERM "$(cat /fresh-check/server.pid)"'
  local _
  for _ in $(seq 1 60); do [ -f "$logs/server.rc" ] && break; sleep 0.5; done
  [ -f "$logs/server.rc" ] || { echo "still running 30 s after SIGTERM"; note "no exit after SIGTERM"; return 1; }
  echo "server exited with $(cat "$logs/server.rc") after SIGTERM"
  note "exit status $(cat "$logs/server.rc")"
  [ "$(cat "$logs/server.rc")" = 0 ]
}

tests() {
  local rc=0
  timeout "$tests_timeout" "$engine" exec -w /root/optrack "$name" scripts/run-tests.sh || rc=$?
  local line
  line=$(grep -E 'tests passed, [0-9]+ tests? failed out of' "$(steplog)" | tail -n1 || true)
  if [ -n "$line" ]; then
    local failed_tests
    failed_tests=$(sed -n '/The following tests FAILED/,$p' "$(steplog)" |
                   grep -E '^\s+[0-9]+ - ' | awk '{print $3}' | paste -sd, - || true)
    local ctest_time
    ctest_time=$(grep -oE 'Total Test time \(real\) = +[0-9.]+ sec' "$(steplog)" | grep -oE '[0-9.]+ sec' | tail -n1 || true)
    note "$line${ctest_time:+ (ctest $ctest_time)}${failed_tests:+ — failed: $failed_tests}"
  elif [ "$rc" -eq 124 ]; then note "timeout after ${tests_timeout}s"
  else note "exit $rc before ctest's summary"; fi
  return "$rc"
}

echo "fresh-check: commit ${commit:0:12}${branch:+ ($branch)} of $repo"
echo "fresh-check: engine $engine, mirror $mirror (from this machine's apt sources unless --mirror), logs $logs"
fatal() { if [ "$last" = FAIL ]; then summary; exit 1; fi; }
step host-packages "apt: what the check needs on this machine" host_packages; fatal
step rootfs "debootstrap --variant=minbase $suite (cached) and image import" rootfs; fatal
step container "start a container from $image" container; fatal
step apt "container's apt at the same mirror; apt-get install git" container_apt; fatal
step clone "git clone of the committed HEAD into ~/optrack" clone; fatal
if [ "$skip_server" -eq 1 ]; then
  skip server "--skip-server"; skip quickstart "--skip-server"; skip server-stop "--skip-server"
else
  step server "scripts/run-server.sh (install, build, serve), wait for /readyz" server
  if [ "$last" = PASS ]; then
    step quickstart "the README's quick start against it (bash -e)" quickstart
    step server-stop "SIGTERM, expect exit 0" server_stop
  else
    skip quickstart "server did not start"; skip server-stop "server did not start"
  fi
fi
if [ "$skip_tests" -eq 1 ]; then
  skip tests "--skip-tests"
else
  step tests "scripts/run-tests.sh" tests
fi
summary
[ "$failed" -eq 0 ]
