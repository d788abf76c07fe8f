#!/usr/bin/python3
"""Memory and load soak of one optrackd: RSS over batteries of mixed traffic, then a timed soak.

A *battery* is one round of the traffic a plant sends, good and bad: path uploads (JSON and
CSV), reachability optimisations and weighted ones (solver children), status reads and long
polls, profile and trajectory downloads (JSON and CSV, several dt), paginated job lists, an SSE
stream to a job's end, path deletions, and malformed requests (broken JSON, a 9 MiB body,
invalid UTF-8, bad page tokens, unknown ids). The script runs `--batteries` of them one after
the other, printing the server's RSS after each, then `--threads` clients run batteries for
`--minutes`, with the RSS sampled every 5 s. At the end every accepted job must be finished.

Printed: the RSS curve, requests, p50/p99 latency, 5xx answers, accepted and lost jobs.

    bench/soak.py build/release/bin/optrackd [--batteries 10] [--minutes 3] [--threads 4]

Debian's python3, stdlib only. Figures for the note, not a test (nothing is asserted but the
lost-job count, which makes the exit status non-zero).
"""
import argparse
import http.client
import json
import math
import os
import random
import shutil
import subprocess
import sys
import tempfile
import threading
import time


def rss_mb(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def threads_of(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("Threads:"):
                return int(line.split()[1])
    return 0


class Stats:
    def __init__(self):
        self.lock = threading.Lock()
        self.latencies = []
        self.requests = 0
        self.errors_5xx = 0
        self.transport_errors = 0
        self.accepted = []

    def add(self, ms, status):
        with self.lock:
            self.requests += 1
            self.latencies.append(ms)
            if status >= 500:
                self.errors_5xx += 1


class Client:
    def __init__(self, port, stats):
        self.port, self.stats = port, stats
        self.conn = None

    def call(self, method, path, body=None, headers=None, raw=False):
        hdrs = dict(headers or {})
        if body is not None and not isinstance(body, (bytes, str)):
            body = json.dumps(body)
            hdrs.setdefault("Content-Type", "application/json")
        for attempt in range(2):
            if self.conn is None:
                self.conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=120)
            t0 = time.monotonic()
            try:
                self.conn.request(method, path, body=body, headers=hdrs)
                r = self.conn.getresponse()
                data = r.read()
            except (OSError, http.client.HTTPException):
                self.conn.close()
                self.conn = None
                if attempt == 1:
                    with self.stats.lock:
                        self.stats.transport_errors += 1
                    return 0, None
                continue
            self.stats.add(1e3 * (time.monotonic() - t0), r.status)
            if r.getheader("Connection", "").lower() == "close":
                self.conn.close()
                self.conn = None
            if raw:
                return r.status, data
            try:
                return r.status, json.loads(data) if data else None
            except ValueError:
                return r.status, data
        return 0, None

    def wait(self, job_id):
        for _ in range(60):
            st, j = self.call("GET", f"/v1/jobs/{job_id}?wait=10")
            if st == 200 and j.get("done"):
                return j
        return None


def path_body(rng, n=80, joints=2):
    q = []
    for i in range(n):
        s = i / (n - 1)
        q.append([0.5 * math.sin(3 * s + rng.random() * 0.01), s - 0.2 * s * s][:joints])
    return q


def problem(rng, weight=0.0):
    p = {"name": "soak", "q": path_body(rng),
         "model": {"inertia": [[1.0, 0.1], [0.1, 0.5]]},
         "limits": {"torque_min": [-2.0, -1.0], "torque_max": [2.0, 1.5]}}
    if weight:
        p["options"] = {"derivative_weight": weight}
    return p


def battery(c, rng, stats):
    # Paths: JSON and CSV.
    ids = []
    for k in range(3):
        st, p = c.call("POST", "/v1/paths", {"name": f"p{k}", "q": path_body(rng)})
        if st == 201:
            ids.append(p["id"])
    csv = "s,q1,q2\n" + "".join(f"{i / 59},{0.3 * i / 59},{1 - i / 59}\n" for i in range(60))
    st, p = c.call("POST", "/v1/paths", csv, {"Content-Type": "text/csv"})
    if st == 201:
        ids.append(p["id"])
    # Optimisations: many fast ones, two in solver children.
    jobs = []
    for k in range(16):
        st, j = c.call("POST", "/v1/optimisations", problem(rng, 1e-3 if k < 2 else 0.0))
        if st == 202:
            jobs.append(j["id"])
    for pid in ids[:2]:
        st, j = c.call("POST", "/v1/optimisations",
                       {"path_id": pid, "limits": {"velocity_max": [1.0, 1.0],
                                                   "acceleration_max": [5.0, 5.0]}})
        if st == 202:
            jobs.append(j["id"])
    with stats.lock:
        stats.accepted.extend(jobs)
    done = [c.wait(j) for j in jobs]
    ok = [j for j in done if j and j["state"] == "succeeded"]
    # Downloads.
    for j in ok[:6]:
        c.call("GET", f"/v1/optimisations/{j['id']}/profile", raw=True)
        c.call("GET", f"/v1/optimisations/{j['id']}/trajectory?dt=0.004", raw=True)
        c.call("GET", f"/v1/optimisations/{j['id']}/trajectory.csv?dt=0.001", raw=True)
    # Lists and pages.
    st, page = c.call("GET", "/v1/jobs?page_size=5")
    for _ in range(3):
        token = (page or {}).get("next_page_token") if isinstance(page, dict) else None
        if not token:
            break
        st, page = c.call("GET", f"/v1/jobs?page_size=5&page_token={token}")
    c.call("GET", "/v1/paths?page_size=20")
    # An SSE stream to a job's end (a fresh connection: the stream holds it).
    st, j = c.call("POST", "/v1/optimisations", problem(rng))
    if st == 202:
        with stats.lock:
            stats.accepted.append(j["id"])
        sse = http.client.HTTPConnection("127.0.0.1", c.port, timeout=60)
        t0 = time.monotonic()
        sse.request("GET", f"/v1/jobs/{j['id']}/events")
        r = sse.getresponse()
        r.read()
        stats.add(1e3 * (time.monotonic() - t0), r.status)
        sse.close()
    # Bad input.
    bad = [("POST", "/v1/paths", b'{"name": "x", "q": [[1, 2], [3', {"Content-Type": "application/json"}),
           ("POST", "/v1/paths", b"x" * (9 << 20), {"Content-Type": "application/json"}),
           ("POST", "/v1/optimisations", b'{"path_id": "\xff\xfe"}', {"Content-Type": "application/json"}),
           ("GET", "/v1/jobs?page_token=%ff%00", None, {}),
           ("GET", "/v1/jobs/00000000-0000-4000-8000-000000000000", None, {}),
           ("POST", "/v1/optimisations", b'{"q": [[1e400]]}', {"Content-Type": "application/json"}),
           ("GET", "/v1/optimisations/nope/trajectory?dt=1e-300", None, {}),
           ("POST", "/v1/paths", b"s,q1\n0,\xff\n", {"Content-Type": "text/csv"})]
    for method, path, body, headers in bad:
        c.call(method, path, body, headers, raw=True)
    for pid in ids[:2]:
        c.call("DELETE", f"/v1/paths/{pid}", raw=True)


def percentile(v, p):
    v = sorted(v)
    return v[min(len(v) - 1, int(round(p / 100.0 * (len(v) - 1))))] if v else float("nan")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("optrackd")
    ap.add_argument("--batteries", type=int, default=10)
    ap.add_argument("--minutes", type=float, default=3.0)
    ap.add_argument("--threads", type=int, default=4)
    ap.add_argument("--env", action="append", default=[], help="NAME=VALUE for the server")
    args = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="optrack-soak-")
    env = dict(os.environ)
    for kv in args.env:
        k, _, v = kv.partition("=")
        env[k] = v
    proc = subprocess.Popen([args.optrackd, "--port", "0", "--db", os.path.join(tmp, "soak.db"),
                             "--log-level", "error"], stdout=subprocess.PIPE, text=True, env=env)
    port = int(proc.stdout.readline().strip().rsplit(":", 1)[1])
    stats = Stats()
    rng = random.Random(7)
    try:
        print(f"soak of optrackd pid {proc.pid}, {os.cpu_count()} cores; RSS at start "
              f"{rss_mb(proc.pid):.1f} MB")
        c = Client(port, stats)
        for b in range(args.batteries):
            battery(c, rng, stats)
            print(f"  after battery {b + 1:2d}: RSS {rss_mb(proc.pid):6.1f} MB, "
                  f"{threads_of(proc.pid)} threads, {stats.requests} requests")
        stop = time.monotonic() + 60.0 * args.minutes

        def worker(seed):
            cl = Client(port, stats)
            r = random.Random(seed)
            while time.monotonic() < stop:
                battery(cl, r, stats)

        workers = [threading.Thread(target=worker, args=(i,)) for i in range(args.threads)]
        for w in workers:
            w.start()
        t0 = time.monotonic()
        while any(w.is_alive() for w in workers):
            time.sleep(5)
            print(f"  soak {time.monotonic() - t0:5.0f} s: RSS {rss_mb(proc.pid):6.1f} MB, "
                  f"{threads_of(proc.pid)} threads, {stats.requests} requests, "
                  f"{stats.errors_5xx} 5xx")
        for w in workers:
            w.join()
        lost = 0
        for j in stats.accepted:
            st, rec = c.call("GET", f"/v1/jobs/{j}")
            if st != 200 or not rec.get("done"):
                lost += 1
        print(f"requests {stats.requests}, p50 {percentile(stats.latencies, 50):.1f} ms, "
              f"p99 {percentile(stats.latencies, 99):.1f} ms, 5xx {stats.errors_5xx}, transport "
              f"errors {stats.transport_errors}, jobs accepted {len(stats.accepted)}, lost {lost}; "
              f"RSS at the end {rss_mb(proc.pid):.1f} MB")
        return 1 if lost else 0
    finally:
        proc.terminate()
        proc.wait(timeout=60)
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
