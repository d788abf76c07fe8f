#!/usr/bin/env python3
"""Starts optrackd on an ephemeral port and checks that real responses of the main routes
match the schemas api/openapi.yaml declares for them (status code, content type, body).
Debian's own python3-yaml and python3-jsonschema only."""
import json, os, subprocess, sys, tempfile, urllib.request, urllib.error, math

import yaml
from jsonschema import Draft202012Validator, RefResolver

optrackd, spec_path = sys.argv[1], sys.argv[2]
spec = yaml.safe_load(open(spec_path))
# Local '#/components/...' refs inside a response schema resolve against the whole document.
resolver = RefResolver.from_schema(spec)

def schema_for(path, method, status, ctype):
    op = spec["paths"][path][method]
    resp = op["responses"][str(status)]
    if "$ref" in resp:
        resp = spec["components"]["responses"][resp["$ref"].split("/")[-1]]
    return resp["content"][ctype]["schema"]

checked = 0
def check(path_template, method, url, status, data=None, ctype="application/json", headers=None):
    global checked
    req = urllib.request.Request(base + url, data=data, method=method.upper(), headers=headers or {})
    if data is not None:
        req.add_header("Content-Type", "application/json")
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            code, body, rtype = r.status, r.read(), r.headers.get("Content-Type")
    except urllib.error.HTTPError as e:
        code, body, rtype = e.code, e.read(), e.headers.get("Content-Type")
    assert code == status, f"{method} {url}: {code} != {status}: {body[:300]}"
    declared = spec["paths"][path_template]["get" if method == "head" else method]["responses"]
    assert str(code) in declared, f"{method} {path_template}: {code} not documented"
    if code in (204, 304) or method == "head":
        checked += 1
        return None
    mt = rtype.split(";")[0]
    schema = schema_for(path_template, method, code, mt)
    if mt.endswith("json"):
        doc = json.loads(body)
        v = Draft202012Validator(schema, resolver=resolver)
        errors = list(v.iter_errors(doc))
        assert not errors, f"{method} {url}: {errors[0].message} at {list(errors[0].absolute_path)}"
    checked += 1
    return json.loads(body) if mt.endswith("json") else body

with tempfile.TemporaryDirectory() as tmp:
    proc = subprocess.Popen([optrackd, "--port", "0", "--db", os.path.join(tmp, "t.db")],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        line = proc.stdout.readline()
        base = line.strip().split("listening on ")[1]
        for _ in range(200):
            try:
                urllib.request.urlopen(base + "/readyz", timeout=5)
                break
            except Exception:
                continue
        check("/livez", "get", "/livez", 200)
        check("/readyz", "get", "/readyz", 200)
        check("/metrics", "get", "/metrics", 200)
        q = [[0.5 * math.sin(3 * s), s] for s in [i / 59 for i in range(60)]]
        path = check("/v1/paths", "post", "/v1/paths", 201, json.dumps({"name": "c", "q": q}).encode())
        check("/v1/paths", "post", "/v1/paths", 422, json.dumps({"q": [[1]]}).encode())
        check("/v1/paths", "get", "/v1/paths", 200)
        check("/v1/paths/{id}", "get", f"/v1/paths/{path['id']}?include=samples", 200)
        check("/v1/paths/{id}", "get", "/v1/paths/00000000-0000-4000-8000-000000000000", 404)
        check("/v1/paths/{id}/samples", "get", f"/v1/paths/{path['id']}/samples", 200)
        body = {"path_id": path["id"],
                "model": {"inertia": [[1, 0], [0, 0.5]], "viscous": None},
                "limits": {"torque_min": [-2, -1], "torque_max": [2, 1.5]}}
        job = check("/v1/optimisations", "post", "/v1/optimisations", 202, json.dumps(body).encode())
        check("/v1/optimisations", "post", "/v1/optimisations", 400, b"{oops")
        done = check("/v1/jobs/{id}", "get", f"/v1/jobs/{job['id']}?wait=20", 200)
        assert done["state"] == "succeeded", done
        check("/v1/jobs", "get", "/v1/jobs", 200)
        check("/v1/jobs/{id}", "get", "/v1/jobs/00000000-0000-4000-8000-000000000000", 404)
        check("/v1/optimisations/{id}", "get", f"/v1/optimisations/{job['id']}", 200)
        check("/v1/optimisations/{id}/profile", "get", f"/v1/optimisations/{job['id']}/profile", 200)
        check("/v1/optimisations/{id}/trajectory", "get", f"/v1/optimisations/{job['id']}/trajectory", 200)
        check("/v1/jobs/{id}:cancel", "post", f"/v1/jobs/{job['id']}:cancel", 409, b"{}")
        # The forms around the main flow (through the validating proxy, contract_exchanges_*,
        # their headers are checked too): HEAD, the CSV routes, negotiation, filters, streams.
        check("/v1/jobs/{id}", "head", f"/v1/jobs/{job['id']}", 200)
        check("/v1/optimisations/{id}/trajectory.csv", "get", f"/v1/optimisations/{job['id']}/trajectory.csv?dt=0.05", 200)
        check("/v1/optimisations/{id}/profile.csv", "get", f"/v1/optimisations/{job['id']}/profile.csv", 200)
        check("/v1/paths/{id}/samples.csv", "get", f"/v1/paths/{path['id']}/samples.csv", 200)
        check("/v1/paths/{id}/samples", "get", f"/v1/paths/{path['id']}/samples", 304, headers={"If-None-Match": "*"})
        check("/v1/optimisations/{id}/trajectory", "get", f"/v1/optimisations/{job['id']}/trajectory", 406,
              headers={"Accept": "text/csv"})
        check("/v1/jobs/{id}", "get", f"/v1/jobs/{job['id']}", 406, headers={"Accept": "application/xml"})
        check("/v1/jobs/{id}", "get", f"/v1/jobs/{job['id']}?format=xml", 400)
        check("/v1/jobs", "get", "/v1/jobs?kind=nonsense", 400)
        check("/v1/jobs", "get", "/v1/jobs?kind=optimisation&state=succeeded", 200)
        events = check("/v1/jobs/{id}/events", "get", f"/v1/jobs/{job['id']}/events", 200)
        assert b"event: snapshot" in events and b"event: end" in events, events[:300]
        check("/v1/robot", "get", "/v1/robot", 200)
        check("/v1/robot/state", "get", "/v1/robot/state", 200)
        check("/v1/openapi.yaml", "get", "/v1/openapi.yaml", 200)
        # A method the path does not have: 405 with Allow (the proxy compares it with the document).
        try:
            urllib.request.urlopen(urllib.request.Request(base + f"/v1/jobs/{job['id']}", method="PUT", data=b"{}"))
            raise AssertionError("PUT /v1/jobs/{id} answered 2xx")
        except urllib.error.HTTPError as e:
            assert e.code == 405 and e.headers.get("Allow") == "GET, HEAD", (e.code, e.headers.get("Allow"))
        checked += 1
        check("/v1/paths/{id}", "delete", f"/v1/paths/{path['id']}", 204)
    finally:
        proc.terminate()
        proc.wait(timeout=10)
print(f"{checked} passed, 0 failed")
