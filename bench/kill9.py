#!/usr/bin/python3
"""kill -9 during every job kind and during SSE streams, many times, on one database.

Each cycle starts optrackd on the same SQLite file, submits a mix — reachability
optimisations (in-process), weighted ones (solver children), an identification and a real-time
tracking session (robot sessions), opens SSE streams on running jobs (a job's events and the
tracking telemetry) — and kills the server with SIGKILL at a random moment. Then a last start
lets every job finish, and the database is checked with SQLite itself (read-only):

- every accepted job exists once and ended (succeeded, failed or canceled);
- a succeeded job has exactly one result row, of its final attempt;
- a robot session had one attempt (never re-run) and, if cut by a kill, ended `interrupted`;
  one still queued at a kill never starts (attempt 0, `interrupted` at the next start);
- an identification stored its path only if it succeeded, under its own id;
- PRAGMA integrity_check is ok, and no lease is held.

    bench/kill9.py build/release/bin/optrackd [--cycles 30] [--seed 1]

Debian's python3, stdlib only. The CTest run uses --cycles 3; the figures in the note come from
longer runs. Exits non-zero on any violation.
"""
import argparse
import http.client
import json
import os
import random
import shutil
import signal
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time

TERMINAL = {"succeeded", "failed", "canceled"}
ROBOT = {"identification", "tracking"}


class Server:
    def __init__(self, binary, db):
        self.proc = subprocess.Popen([binary, "--port", "0", "--db", db, "--workers", "2",
                                      "--lease-s", "2", "--max-attempts", "10",
                                      "--log-level", "error"],
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        line = self.proc.stdout.readline()
        self.port = int(line.strip().rsplit(":", 1)[1])

    def call(self, method, path, body=None, timeout=30):
        c = http.client.HTTPConnection("127.0.0.1", self.port, timeout=timeout)
        try:
            c.request(method, path, body=json.dumps(body) if body is not None else None,
                      headers={"Content-Type": "application/json"} if body is not None else {})
            r = c.getresponse()
            data = r.read()
            return r.status, (json.loads(data) if data else None)
        finally:
            c.close()

    def wait(self, job_id, rounds=30):
        for _ in range(rounds):
            st, j = self.call("GET", f"/v1/jobs/{job_id}?wait=10", timeout=60)
            if st == 200 and j["done"]:
                return j
        return None

    def kill(self):
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait()


def problem(rng, weight=0.0):
    n = 80
    q = [[0.5 * (i / (n - 1)) ** 2 + 0.01 * rng.random(), 1.0 - i / (n - 1)] for i in range(n)]
    p = {"name": "k9", "q": q, "model": {"inertia": [[1.0, 0.1], [0.1, 0.5]]},
         "limits": {"torque_min": [-2.0, -1.0], "torque_max": [2.0, 1.5]}}
    if weight:
        p["options"] = {"derivative_weight": weight}
    return p


def stream(port, path, stop):
    """Reads an SSE stream until it ends, the server dies or `stop` is set."""
    try:
        c = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
        c.request("GET", path)
        r = c.getresponse()
        while not stop.is_set():
            if not r.read1(4096) if hasattr(r, "read1") else not r.read(1):
                break
    except (OSError, http.client.HTTPException):
        pass


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("optrackd")
    ap.add_argument("--cycles", type=int, default=30)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    rng = random.Random(args.seed)
    tmp = tempfile.mkdtemp(prefix="optrack-kill9-")
    db = os.path.join(tmp, "k9.db")
    accepted = {}  # id -> kind
    killed_during = {"optimisation": 0, "identification": 0, "tracking": 0, "sse": 0}
    violations = []
    try:
        # A plan for the tracking sessions (from an identified bar), made before any kill.
        s = Server(args.optrackd, db)
        _, ident = s.call("POST", "/v1/identifications", {"bar": "preset:straight", "seed": 3})
        ident = s.wait(ident["id"])
        _, opt = s.call("POST", "/v1/optimisations", {"path_id": ident["summary"]["path_id"]})
        opt = s.wait(opt["id"])
        plan = opt["id"]
        accepted[ident["id"]] = "identification"
        accepted[opt["id"]] = "optimisation"
        s.call("POST", "/v1/robot/state:reset", {})
        s.kill()
        t0 = time.monotonic()
        for cycle in range(args.cycles):
            s = Server(args.optrackd, db)
            stop = threading.Event()
            streams = []
            submitted = []
            for k in range(6):
                st, j = s.call("POST", "/v1/optimisations", problem(rng, 1e-3 if k < 2 else 0.0))
                if st == 202:
                    submitted.append((j["id"], "optimisation"))
            robot = [("/v1/identifications", {"bar": "preset:straight", "seed": cycle}, "identification"),
                     ("/v1/tracking-sessions", {"optimisation_id": plan, "pace": "realtime"}, "tracking")]
            rng.shuffle(robot)
            for url, body, kind in robot:
                st, j = s.call("POST", url, body)
                if st == 202:
                    submitted.append((j["id"], kind))
            for job_id, kind in submitted:
                accepted[job_id] = kind
            for job_id, kind in submitted[:3] + submitted[-2:]:
                path = (f"/v1/tracking-sessions/{job_id}/events" if kind == "tracking"
                        else f"/v1/jobs/{job_id}/events")
                t = threading.Thread(target=stream, args=(s.port, path, stop), daemon=True)
                t.start()
                streams.append(t)
            # Kill while a robot session runs: wait (bounded) until the robot is busy, then a
            # little more. Robot sessions still queued at the kill fail at the next start.
            deadline = time.monotonic() + 15
            while time.monotonic() < deadline:
                _, state = s.call("GET", "/v1/robot/state")
                if (state or {}).get("mode") == "busy":
                    break
                time.sleep(0.02)
            time.sleep(rng.uniform(0.0, 0.5))
            _, running = s.call("GET", "/v1/jobs?state=running")
            for j in (running or {}).get("jobs", []):
                killed_during[j["kind"]] = killed_during.get(j["kind"], 0) + 1
            killed_during["sse"] += sum(1 for t in streams if t.is_alive())
            s.kill()
            stop.set()
            for t in streams:
                t.join(timeout=10)
        # The last start: everything ends.
        s = Server(args.optrackd, db)
        for job_id in accepted:
            if s.wait(job_id) is None:
                violations.append(f"{job_id} did not end after the last restart")
        s.proc.terminate()
        s.proc.wait(timeout=30)
        elapsed = time.monotonic() - t0

        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
        integrity = con.execute("PRAGMA integrity_check").fetchone()[0]
        if integrity != "ok":
            violations.append(f"integrity_check: {integrity}")
        rows = {r[0]: r for r in con.execute(
            "SELECT id, kind, state, attempt, max_attempts, error_json, lease_owner FROM jobs")}
        results = {}
        for job_id, attempt in con.execute("SELECT job_id, attempt FROM job_results"):
            results.setdefault(job_id, []).append(attempt)
        paths = {}
        for pid, source in con.execute("SELECT id, source FROM paths"):
            paths[pid] = source
        counts = {}
        for job_id, kind in accepted.items():
            r = rows.get(job_id)
            if r is None:
                violations.append(f"{kind} {job_id} lost")
                continue
            _, _, state, attempt, max_attempts, error_json, owner = r
            code = json.loads(error_json).get("code") if error_json else None
            label = state if state != "failed" else f"failed {code}"
            counts[(kind, label)] = counts.get((kind, label), 0) + 1
            if state not in TERMINAL:
                violations.append(f"{kind} {job_id} ended {state}")
            if owner is not None:
                violations.append(f"{kind} {job_id} still leased by {owner}")
            if state == "succeeded" and results.get(job_id) != [attempt]:
                violations.append(f"{kind} {job_id}: results {results.get(job_id)} for attempt {attempt}")
            if kind in ROBOT:
                if attempt not in (0, 1) or max_attempts != 1:
                    violations.append(f"{kind} {job_id} ran {attempt} times (max {max_attempts})")
                if attempt == 0 and not (state == "failed" and code == "interrupted"):
                    violations.append(f"{kind} {job_id} never started but ended {state} {code}")
                if state == "failed" and code not in ("interrupted", "estop_latched", "estop"):
                    violations.append(f"{kind} {job_id} failed with {code}")
            if kind == "identification":
                has_path = job_id in paths
                if has_path != (state == "succeeded"):
                    violations.append(f"identification {job_id} {state} with path={has_path}")
        print(f"{args.cycles} kill -9 cycles in {elapsed:.0f} s; {len(accepted)} jobs accepted; "
              f"killed while running: {killed_during['optimisation']} optimisations, "
              f"{killed_during['identification']} identifications, {killed_during['tracking']} "
              f"tracking sessions; {killed_during['sse']} open SSE streams cut")
        for (kind, state), n in sorted(counts.items()):
            print(f"  {kind:15s} {state:24s} {n}")
        print(f"integrity_check {integrity}; {len(violations)} violation(s)")
        for v in violations[:20]:
            print("  " + v)
        return 1 if violations else 0
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
