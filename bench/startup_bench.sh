#!/usr/bin/env bash
# Start-up of the `optrack` CLI against two programs linked to the same engine, measured in the
# same run in interleaved rounds: bench/startup_reference.cpp (loads libc only) and
# bench/startup_cxx_reference.cpp (any C++ program with iostreams: libstdc++, libm, libgcc_s).
# For each: the shared objects it loads, the dynamic loader's statistics, and wall and CPU time
# per start (median of N, each start spawned and reaped alone). Then `optrack optimise` on a
# 64,000-point grid with and without --out (the complete result is built only for --out).
#   bench/startup_bench.sh [BUILD_DIR] [N]   (default build/release, 300)
#   OPTRACK=/path/to/optrack bench/startup_bench.sh ...   (another optrack instead of BUILD_DIR's)
#   BEFORE=/path/to/optrack bench/startup_bench.sh ...    (also an older optrack, in the same rounds)
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${1:-build/release}/bin
n=${2:-300}
optrack=${OPTRACK:-$bin/optrack}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

python3 - > "$work/small.json" <<'PY'
import json, math
q = [[0.5 * math.sin(3 * s), s - 0.2 * s * s] for s in [i / 59 for i in range(60)]]
print(json.dumps({"q": q, "model": {"inertia": [[1, 0.1], [0.1, 0.5]]},
                  "limits": {"torque_min": [-2, -1], "torque_max": [2, 1.5]},
                  "options": {"grid_points": 200}}))
PY
sed 's/"grid_points": 200/"grid_points": 64000/' "$work/small.json" > "$work/large.json"

for p in "$optrack" ${BEFORE:+"$BEFORE"} "$bin/optrack_startup_reference" "$bin/optrack_startup_cxx_reference"; do
  for _ in 1 2 3 4 5; do LD_DEBUG=statistics "$p" --help 2>&1 >/dev/null; done | awk -v p="$p" -v n="$(ldd "$p" | wc -l)" \
    '/total startup time in dynamic loader/ {c = $(NF-1); if (!m || c < m) m = c} /number of relocations:/ {r = $NF}
     END {printf "%s: %d shared objects (ldd), %s cycles in the dynamic loader (least of 5), %s relocations\n", p, n, m, r}'
done

echo "--- wall and CPU time per start, median of $n interleaved starts each"
before=()
[ -n "${BEFORE:-}" ] && before=("$BEFORE --help" "$BEFORE optimise --problem $work/small.json")
python3 - "$n" "$bin/optrack_startup_reference" "$optrack --help" "$optrack optimise --problem $work/small.json" \
  "${before[@]}" "$bin/optrack_startup_cxx_reference" <<'PY'
import os, sys, time, statistics as st
n, commands = int(sys.argv[1]), [c.split() for c in sys.argv[2:]]
devnull = os.open(os.devnull, os.O_WRONLY)
wall = {i: [] for i in range(len(commands))}
cpu = {i: [] for i in range(len(commands))}
for _ in range(n):
    for i, c in enumerate(commands):
        t0 = time.perf_counter()
        pid = os.posix_spawn(c[0], c, os.environ, file_actions=[(os.POSIX_SPAWN_DUP2, devnull, 1)])
        _, status, ru = os.wait4(pid, 0)
        wall[i].append((time.perf_counter() - t0) * 1e3)
        cpu[i].append((ru.ru_utime + ru.ru_stime) * 1e3)
        assert os.waitstatus_to_exitcode(status) == 0, c
ref = st.median(wall[0])
for i, c in enumerate(commands):
    w = sorted(wall[i])
    print(f"{c[0]:48s} {' '.join(os.path.basename(a) for a in c[1:]):26s} wall p50 {st.median(w):6.2f} ms "
          f"(p10 {w[len(w) // 10]:.2f}, p90 {w[9 * len(w) // 10]:.2f}), CPU p50 {st.median(cpu[i]):6.2f} ms, "
          f"wall / libc reference {st.median(w) / ref:.2f}")
PY

echo "--- optrack optimise, 64,000 grid points: wall time and the engine's solve time (median of 5, interleaved)"
python3 - "$optrack" "$work/large.json" "$work/r.json" <<'PY'
import json, subprocess, sys, time, statistics as st
optrack, problem, out = sys.argv[1:]
runs = {"without --out": [], "with --out": []}
for _ in range(5):
    for label, extra in (("without --out", []), ("with --out", ["--out", out])):
        t0 = time.perf_counter()
        p = subprocess.run([optrack, "optimise", "--problem", problem] + extra, capture_output=True, text=True, check=True)
        runs[label].append(((time.perf_counter() - t0) * 1e3, json.loads(p.stdout)["solve_time_s"] * 1e3))
for label, r in runs.items():
    print(f"{label:14s}: wall {st.median(w for w, _ in r):6.1f} ms, solve {st.median(s for _, s in r):6.1f} ms "
          f"(wall range {min(w for w, _ in r):.1f}-{max(w for w, _ in r):.1f})")
PY
