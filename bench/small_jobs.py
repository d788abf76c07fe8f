#!/usr/bin/python3
"""The small reachability job of the benchmarks, and a client running many of them end to end.

    bench/small_jobs.py body              the request body (60 samples, 2 joints, torque limits)
    bench/small_jobs.py run BASE N LABEL  N jobs on one connection: each POSTed, then each one's
                                          GET ?wait until it is done (every one must succeed);
                                          prints "LABEL: N small optimisation jobs end to end
                                          in S s = R jobs/s"

Debian's python3, stdlib only (bench/http_bench.sh, bench/job_callgrind.sh).
"""
import http.client
import json
import math
import sys
import time
import urllib.parse


def body():
    q = [[0.5 * math.sin(3 * s), s - 0.2 * s * s] for s in [i / 59 for i in range(60)]]
    return json.dumps({"q": q, "model": {"inertia": [[1, 0.1], [0.1, 0.5]]},
                       "limits": {"torque_min": [-2, -1], "torque_max": [2, 1.5]}})


def run(base, n, label):
    text = body()
    u = urllib.parse.urlparse(base)
    c = http.client.HTTPConnection(u.hostname, u.port, timeout=120)
    t0 = time.time()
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
            sys.exit(f"job {i} ended {j['state']}: {j.get('error')}")
    dt = time.time() - t0
    print(f"{label}: {n} small optimisation jobs end to end in {dt:.2f} s = {n / dt:.0f} jobs/s")


if __name__ == "__main__":
    if sys.argv[1:2] == ["body"]:
        print(body())
    elif sys.argv[1:2] == ["run"] and len(sys.argv) == 5:
        run(sys.argv[2], int(sys.argv[3]), sys.argv[4])
    else:
        sys.exit(__doc__)
