#!/usr/bin/python3
"""Slow, idle and greedy clients against a real optrackd on loopback (docs/architecture.md §6.2).

1. 200 hostile connections at once — 150 sending a request one byte every 0.4 s (reconnecting
   when the server drops them) and 50 idle ones — from 127.0.0.2..5, while 127.0.0.1 probes
   /livez and an authorised GET /v1/jobs on fresh connections: every probe is answered; the
   latencies are printed (p50/p99/max). The bound asserted is a liveness bound (1 s: before,
   such clients delayed /livez by 5 to 14 s), not the performance figure.
2. A request that never completes (one byte every 0.1 s) is closed by the request deadline.
3. The per-client cap: with 64 connections open from one address the next one gets 503
   too_many_connections at once; other addresses are served.

    slow_clients.py OPTRACKD     (Debian's python3, stdlib only; exits non-zero on failure)
"""
import http.client
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time

TOKEN = "slow-clients-test-token"
REQUEST_TIMEOUT_S = 2
CAP = 64
failures = []


def check(cond, what):
    print(("ok   " if cond else "FAIL ") + what)
    if not cond:
        failures.append(what)


def connect(port, source):
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.bind((source, 0))
    s.settimeout(10)
    s.connect(("127.0.0.1", port))
    return s


def probe(port, path, headers):
    t0 = time.monotonic()
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    c.request("GET", path, headers=headers)
    r = c.getresponse()
    r.read()
    c.close()
    return r.status, 1e3 * (time.monotonic() - t0)


def pct(v, p):
    v = sorted(v)
    return v[min(len(v) - 1, int(round(p / 100.0 * (len(v) - 1))))]


class Dripper:
    """Keeps `n` connections per source address sending a request one byte at a time."""

    def __init__(self, port, sources, n, interval):
        self.port, self.interval = port, interval
        self.request = b"GET /v1/jobs HTTP/1.1\r\nHost: x\r\nX-Pad: " + b"a" * 4000 + b"\r\n\r\n"
        self.slots = [[src, None, 0] for src in sources for _ in range(n)]
        self.stop = threading.Event()
        self.reconnects = 0
        self.thread = threading.Thread(target=self.run, daemon=True)

    def run(self):
        while not self.stop.is_set():
            for slot in self.slots:
                src, s, off = slot
                try:
                    if s is None:
                        s = connect(self.port, src)
                        off = 0
                        self.reconnects += 1
                    s.send(self.request[off:off + 1])
                    slot[1], slot[2] = s, off + 1
                except OSError:
                    if s is not None:
                        s.close()
                    slot[1], slot[2] = None, 0
            self.stop.wait(self.interval)
        for slot in self.slots:
            if slot[1] is not None:
                slot[1].close()


def main():
    binary = sys.argv[1]
    tmp = tempfile.mkdtemp(prefix="optrack-slow-")
    proc = subprocess.Popen(
        [binary, "--port", "0", "--db", os.path.join(tmp, "t.db"), "--log-level", "warn",
         "--api-token", TOKEN, "--request-timeout-s", str(REQUEST_TIMEOUT_S),
         "--max-connections-per-client", str(CAP), "--keepalive-timeout-s", "2"],
        stdout=subprocess.PIPE, text=True)
    try:
        port = int(proc.stdout.readline().strip().rsplit(":", 1)[1])
        auth = {"Authorization": "Bearer " + TOKEN}
        check(probe(port, "/livez", {})[0] == 200, "server up")

        # 1. 150 dripping + 50 idle connections, then probes from 127.0.0.1.
        dripper = Dripper(port, ["127.0.0.2", "127.0.0.3", "127.0.0.4"], 50, 0.4)
        dripper.thread.start()
        idle = [connect(port, "127.0.0.5") for _ in range(50)]
        time.sleep(0.5)  # let the hostile connections settle in (not a synchronisation)
        live, jobs, statuses = [], [], []
        # Probes for 2.5 request deadlines, so that the dripping connections are dropped
        # (and come back) meanwhile.
        t_end = time.monotonic() + 2.5 * REQUEST_TIMEOUT_S
        while len(live) < 100 or time.monotonic() < t_end:
            time.sleep(0.01)
            st, ms = probe(port, "/livez", {})
            statuses.append(st)
            live.append(ms)
            st, ms = probe(port, "/v1/jobs", auth)
            statuses.append(st)
            jobs.append(ms)
        dripper.stop.set()
        dripper.thread.join()
        for s in idle:
            s.close()
        check(all(s == 200 for s in statuses), "every probe answered 200 under 200 hostile connections")
        for name, v in (("/livez", live), ("GET /v1/jobs (authorised)", jobs)):
            print(f"     {name}: p50 {pct(v, 50):.1f} ms, p99 {pct(v, 99):.1f} ms, max {max(v):.1f} ms")
        check(pct(live, 99) < 1000 and pct(jobs, 99) < 1000,
              "liveness: p99 of both probes under 1 s (figures above)")
        check(dripper.reconnects > 150, f"the request deadline dropped dripping connections "
                                       f"({dripper.reconnects - 150} reconnects)")

        # 2. One never-ending request is closed by the deadline.
        s = connect(port, "127.0.0.7")
        t0 = time.monotonic()
        closed_after = None
        try:
            for i in range(200):
                s.send(b"G" if i == 0 else b"a")
                time.sleep(0.1)
        except OSError:
            closed_after = time.monotonic() - t0
        if closed_after is None:
            try:
                s.settimeout(2)
                closed_after = time.monotonic() - t0 if s.recv(1) == b"" else None
            except OSError:
                closed_after = time.monotonic() - t0
        s.close()
        check(closed_after is not None and closed_after < REQUEST_TIMEOUT_S + 3,
              f"a request dripping past the {REQUEST_TIMEOUT_S} s deadline is closed "
              f"(after {closed_after if closed_after is None else round(closed_after, 2)} s)")

        # 3. The per-client cap.
        held = [connect(port, "127.0.0.8") for _ in range(CAP)]
        time.sleep(0.2)  # the server accepts them (not a synchronisation: checked below)
        extra = connect(port, "127.0.0.8")
        data = b""
        try:
            while True:
                chunk = extra.recv(4096)
                if not chunk:
                    break
                data += chunk
        except OSError:
            pass
        extra.close()
        head, _, body = data.partition(b"\r\n\r\n")
        ok = head.startswith(b"HTTP/1.1 503") and b"application/problem+json" in head
        code = json.loads(body).get("code") if ok else None
        check(ok and code == "too_many_connections",
              f"connection {CAP + 1} from one address: 503 too_many_connections ({head[:40]!r})")
        check(probe(port, "/livez", {})[0] == 200, "another address is served meanwhile")
        # The e-stop is served over the cap: an operator whose own tabs, streams or long polls
        # hold every connection is never locked out of it (outside check D3: it was 503 and
        # did not latch).
        stop = connect(port, "127.0.0.8")
        stop.sendall(b"POST /v1/robot/state:estop HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer "
                     + TOKEN.encode() + b"\r\nContent-Length: 0\r\n\r\n")
        data = b""
        try:
            while True:
                chunk = stop.recv(4096)
                if not chunk:
                    break
                data += chunk
        except OSError:
            pass
        stop.close()
        check(data.startswith(b"HTTP/1.1 200"), f"an e-stop over the cap is served ({data[:40]!r})")
        c = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
        c.request("GET", "/v1/robot/state", headers=auth)
        state = json.loads(c.getresponse().read())
        c.close()
        check(state.get("mode") == "estop", f"and latched ({state})")
        for s in held:
            s.close()
        check(proc.poll() is None, "server still running")
    finally:
        proc.terminate()
        proc.wait(timeout=30)
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"{len(failures)} failure(s)")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
