#!/usr/bin/env python3
"""The server's route table against api/openapi.yaml: starts optrackd, reads the routes it
registered (/metrics: optrack_http_route_info, one series per route and method) and
requires the document to have exactly those operations, with a camelCase operationId each,
and the statuses every route of its sort can answer: 400, 414 and 406 everywhere (negotiation; the
e-stop excepted, which takes any request), 401 on /v1 (with an API token), 413 and 415 on a POST
that reads a body, 304 where If-None-Match is taken.
HEAD is no operation of its own: every GET answers it (cpp-httplib serves it from the GET's
handler), which the document's conventions say (info.description) and this checks on the
server: HEAD of every GET route has the GET's status and no body, and a 405 lists HEAD beside GET.
  route_table.py OPTRACKD api/openapi.yaml
"""
import http.client
import os
import re
import subprocess
import sys
import tempfile
import urllib.request

import yaml

optrackd, doc_path = sys.argv[1], sys.argv[2]
doc = yaml.safe_load(open(doc_path))
with tempfile.TemporaryDirectory() as tmp:
    proc = subprocess.Popen([optrackd, "--port", "0", "--db", os.path.join(tmp, "t.db")],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        base = proc.stdout.readline().strip().split("listening on ")[1]
        metrics = urllib.request.urlopen(base + "/metrics", timeout=30).read().decode()
        head_failures = []
        host = base.split("://")[1].rstrip("/")
        for r, m in re.findall(r'optrack_http_route_info\{route="([^"]+)",method="([^"]+)"\} 1', metrics):
            if m != "GET":
                continue
            target = r.replace("{id}", "nope")
            answers = {}
            for method in ("GET", "HEAD"):
                conn = http.client.HTTPConnection(host, timeout=30)
                conn.request(method, target)
                resp = conn.getresponse()
                answers[method] = (resp.status, resp.read(), resp.getheader("Content-Type"))
                conn.close()
            if answers["HEAD"][0] != answers["GET"][0] or answers["HEAD"][2] != answers["GET"][2]:
                head_failures.append(f"HEAD {r}: {answers['HEAD'][0]} {answers['HEAD'][2]}, "
                                     f"GET {answers['GET'][0]} {answers['GET'][2]}")
            if answers["HEAD"][1]:
                head_failures.append(f"HEAD {r}: has a body")
        conn = http.client.HTTPConnection(host, timeout=30)
        conn.request("DELETE", "/livez")
        resp = conn.getresponse()
        resp.read()
        if resp.status != 405 or resp.getheader("Allow") != "GET, HEAD":
            head_failures.append(f"DELETE /livez: {resp.status}, Allow {resp.getheader('Allow')!r}")
        conn.close()
    finally:
        proc.terminate()
        proc.wait(timeout=30)
served = {(m, r) for r, m in re.findall(r'optrack_http_route_info\{route="([^"]+)",method="([^"]+)"\} 1', metrics)}
documented = {(m.upper(), t) for t, item in doc["paths"].items() for m in item
              if m in ("get", "post", "put", "delete", "patch")}
failures = list(head_failures)
if "answers `HEAD`" not in doc["info"]["description"]:
    failures.append("info.description does not say that every GET answers HEAD")
for m, r in sorted(served - documented):
    failures.append(f"served, not in the document: {m} {r}")
for m, r in sorted(documented - served):
    failures.append(f"in the document, not served: {m} {r}")
ids = set()
for template, item in doc["paths"].items():
    for method, op in item.items():
        if method not in ("get", "post", "put", "delete", "patch"):
            continue
        where = f"{method.upper()} {template}"
        oid = op.get("operationId", "")
        if not re.fullmatch(r"[a-z][a-zA-Z0-9]*", oid) or oid in ids:
            failures.append(f"{where}: operationId {oid!r} missing, not camelCase or not unique")
        ids.add(oid)
        codes = set(op.get("responses", {}))
        need = {"400", "414"}
        if not template.endswith(":estop"):
            need.add("406")
        if template.startswith("/v1/"):
            need.add("401")
        if method == "post" and not template.endswith(":estop"):
            need |= {"413", "415"}
        params = [p.get("$ref", p.get("name", "")) for p in op.get("parameters", [])]
        if any("IfNoneMatch" in p or p == "If-None-Match" for p in params):
            need.add("304")
        for code in sorted(need - codes):
            failures.append(f"{where}: status {code} not documented")
for f in failures:
    print(f)
print(f"route table: {len(served)} routes served, {len(documented)} operations documented, "
      f"{len(failures)} problems")
print(f"{0 if failures else 1} passed, {1 if failures else 0} failed")
sys.exit(1 if failures else 0)
