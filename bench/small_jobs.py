#!/usr/bin/python3
"""The small reachability job of the benchmarks, and a client running many of them end to end.

    bench/small_jobs.py body              the request body (60 samples, 2 joints, torque limits)
    bench/small_jobs.py run BASE N LABEL [CLIENTS]
                                          N jobs on one connection: each POSTed, then each one's
                                          GET ?wait until it is done (every one must succeed);
                                          prints "LABEL: N small optimisation jobs end to end
                                          in S s = R jobs/s". With CLIENTS > 1, that many
                                          clients at once, each on its own connection with its
                                          share of the N jobs (a line of cells submitting
                                          together, not one client waiting for each answer).

Debian's python3, stdlib only (bench/http_bench.sh, bench/job_callgrind.sh).
"""
import http.client
import json
import math
import sys
import threading
import time
import urllib.parse


def body():
    q = [[0.5 * math.sin(3 * s), s - 0.2 * s * s] for s in [i / 59 for i in range(60)]]
    return json.dumps({"q": q, "model": {"inertia": [[1, 0.1], [0.1, 0.5]]},
                       "limits": {"torque_min": [-2, -1], "torque_max": [2, 1.5]}})


def one_client(base, n, text, failures):
    u = urllib.parse.urlparse(base)
    c = http.client.HTTPConnection(u.hostname, u.port, timeout=120)
    ids = []
    for _ in range(n):
        c.request("POST", "/v1/optimisations", text, {"Content-Type": "application/json"})
        ids.append(json.loads(c.getresponse().read())["id"])
    for i in ids:
        while True:
            c.request("GET", f"/v1/jobs/{i}?wait=30")
            j = json.loads(c.getresponse().read())
            if j["done"]:
                break
        if j["state"] != "succeeded":
            failures.append(f"job {i} ended {j['state']}: {j.get('error')}")


def run(base, n, label, clients=1):
    text = body()
    failures = []
    t0 = time.time()
    if clients == 1:
        one_client(base, n, text, failures)
    else:
        shares = [n // clients + (1 if k < n % clients else 0) for k in range(clients)]
        threads = [threading.Thread(target=one_client, args=(base, m, text, failures)) for m in shares]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    dt = time.time() - t0
    if failures:
        sys.exit(failures[0])
    who = "" if clients == 1 else f" ({clients} clients)"
    print(f"{label}: {n} small optimisation jobs end to end{who} in {dt:.2f} s = {n / dt:.0f} jobs/s")


if __name__ == "__main__":
    if sys.argv[1:2] == ["body"]:
        print(body())
    elif sys.argv[1:2] == ["run"] and len(sys.argv) in (5, 6):
        run(sys.argv[2], int(sys.argv[3]), sys.argv[4], int(sys.argv[5]) if len(sys.argv) == 6 else 1)
    else:
        sys.exit(__doc__)
