#!/usr/bin/python3
"""kill -9 under a burst of concurrent submissions: no acknowledged job is lost.

The writes of optrackd are committed in groups (docs/architecture.md §5.5): concurrent POSTs
share transactions and fsyncs, with the workers' outcomes, which are pipelined (a worker runs
its next job before that commit, §5.2), and the WAL's writes are gathered until each sync. Each cycle starts optrackd on a fresh database, has 8 clients
POST small optimisations as fast as they are answered, kills the server with SIGKILL after a
second or so, and checks with SQLite itself that every job answered 202 has its row.

    bench/kill9_burst.py build/release/bin/optrackd [--cycles 5]

Debian's python3, stdlib only. The CTest run uses --cycles 2. Exits non-zero on a lost job.
"""
import argparse
import http.client
import json
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from small_jobs import body  # noqa: E402


def cycle(binary, index):
    work = tempfile.mkdtemp(prefix="optrack-burst-")
    db = os.path.join(work, "burst.db")
    server = subprocess.Popen([binary, "--port", "0", "--db", db, "--workers", "2", "--queue-max", "100000"],
                              stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    port = int(server.stdout.readline().strip().rsplit(":", 1)[1])
    text, acked, lock, stop = body(), [], threading.Lock(), threading.Event()

    def client():
        c = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
        while not stop.is_set():
            try:
                c.request("POST", "/v1/optimisations", text, {"Content-Type": "application/json"})
                r = c.getresponse()
                data = r.read()
            except (OSError, http.client.HTTPException):
                return  # the server is gone
            if r.status == 202:
                with lock:
                    acked.append(json.loads(data)["id"])

    clients = [threading.Thread(target=client) for _ in range(8)]
    for t in clients:
        t.start()
    time.sleep(1.0 + 0.3 * index)
    os.kill(server.pid, signal.SIGKILL)
    server.wait()
    stop.set()
    for t in clients:
        t.join()
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    rows = {r[0] for r in con.execute("SELECT id FROM jobs")}
    con.close()
    shutil.rmtree(work)
    lost = [i for i in acked if i not in rows]
    print(f"cycle {index}: {len(acked)} jobs acknowledged (202), {len(rows)} rows, {len(lost)} lost")
    return not lost


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("binary")
    ap.add_argument("--cycles", type=int, default=5)
    a = ap.parse_args()
    ok = all([cycle(a.binary, i) for i in range(a.cycles)])
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
