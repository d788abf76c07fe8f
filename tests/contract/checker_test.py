#!/usr/bin/env python3
"""The validating proxy's checker (contract.py) on exchanges made up to break the contract one
way each: it must find every one (a checker that finds nothing would pass every test).
  checker_test.py api/openapi.yaml
"""
import json
import sys

sys.path.insert(0, __file__.rsplit("/", 1)[0])
import contract  # noqa: E402

c = contract.load(sys.argv[1])
JOB_ID = "f839592b-80ec-4cee-bf3f-fa352b10d088"
job = {"id": JOB_ID, "kind": "optimisation", "state": "succeeded", "done": True, "attempt": 1,
       "max_attempts": 3, "cancel_requested": False, "progress": {"fraction": 1, "phase": "solving", "iteration": 3},
       "created_at": "2026-12-17T11:05:14.933Z", "updated_at": "2026-12-17T11:05:15.542Z",
       "started_at": "2026-12-17T11:05:14.942Z", "finished_at": "2026-12-17T11:05:15.542Z",
       "summary": {"status": "optimal", "method": "reachability", "traverse_time_s": 1.6},
       "links": {"self": f"/v1/jobs/{JOB_ID}", "resource": f"/v1/optimisations/{JOB_ID}",
                 "events": f"/v1/jobs/{JOB_ID}/events", "result": f"/v1/optimisations/{JOB_ID}"}}
JSON = [("Content-Type", "application/json"), ("X-Request-Id", "r1")]


def get_job(body, headers=JSON, status=200, target=f"/v1/jobs/{JOB_ID}", method="GET", request_headers=None):
    return dict(method=method, target=target, request_headers=request_headers or {}, request_body=b"",
                status=status, response_headers=headers, response_body=json.dumps(body).encode())


def sse(events, target=f"/v1/jobs/{JOB_ID}/events"):
    text = "".join(f"id: {i + 1}\nevent: {e}\ndata: {json.dumps(d)}\n\n" for i, (e, d) in enumerate(events))
    return dict(method="GET", target=target, request_headers={}, request_body=b"", status=200,
                response_headers=[("Content-Type", "text/event-stream"), ("Cache-Control", "no-store"),
                                  ("X-Request-Id", "r1")], response_body=text.encode())


ident_summary = dict(job, summary={"status": "completed", "figures": {}})
cases = {
    "a valid job": (get_job(job), False),
    "the kind's summary of another kind": (get_job(ident_summary), True),
    "a required member missing": (get_job({k: v for k, v in job.items() if k != "links"}), True),
    "an undocumented status": (get_job(job, status=418), True),
    "an undeclared header": (get_job(job, headers=JSON + [("ETag", '"x"')]), True),
    "a required header missing": (get_job(job, headers=[("Content-Type", "application/json")]), True),
    "a header value off its schema": (get_job(job, headers=JSON + [("Retry-After", "soon")]), True),
    "an undeclared media type": (get_job(job, headers=[("Content-Type", "text/csv"), ("X-Request-Id", "r")]), True),
    "JSON answered to Accept: application/xml": (get_job(job, request_headers={"accept": "application/xml"}), True),
    "a 405 whose Allow differs from the document": (
        get_job({"type": "t", "title": "t", "status": 405, "code": "method_not_allowed"}, method="PUT", status=405,
                headers=[("Content-Type", "application/problem+json"), ("Allow", "GET"), ("X-Request-Id", "r")]), True),
    "an accepted request the document rejects": (dict(
        method="POST", target="/v1/optimisations", request_headers={"content-type": "application/json"},
        request_body=b"{}", status=202, response_body=json.dumps(job).encode(),
        response_headers=JSON + [("Location", "/v1/jobs/x"), ("Retry-After", "1")]), True),
    "a valid job stream": (sse([("snapshot", job), ("end", {"state": "succeeded"})]), False),
    "a stream event of an unknown name": (sse([("snapshot", job), ("gone", {})]), True),
    "a stream event with a bad payload": (sse([("snapshot", {"id": JOB_ID}), ("end", {"state": "succeeded"})]), True),
}
failed = 0
for name, (x, broken) in cases.items():
    found = c.check(x)
    ok = bool(found) == broken
    failed += not ok
    print(f"{'ok  ' if ok else 'FAIL'} {name}: {found[:1] if found else 'no mismatch'}")
print(f"{len(cases) - failed} passed, {failed} failed")
sys.exit(1 if failed else 0)
