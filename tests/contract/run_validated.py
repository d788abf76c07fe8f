#!/usr/bin/env python3
"""Runs a test with every optrackd it starts behind the validating proxy
(tests/contract/validating_optrackd.py), then checks what the proxy recorded: fails on any
exchange that does not match api/openapi.yaml, or when no exchange went through it.
  run_validated.py OPTRACKD REPORT_DIR -- COMMAND ARGS...   ({optrackd} in ARGS: the proxied one)
C++ tests (tests/server/server_process.hpp) take the proxied optrackd from OPTRACK_TEST_OPTRACKD.
"""
import glob
import json
import os
import shutil
import subprocess
import sys

optrackd, report = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
command = sys.argv[sys.argv.index("--") + 1:]
shutil.rmtree(report, ignore_errors=True)
os.makedirs(report)
wrapper = os.path.join(report, "optrackd")
with open(wrapper, "w") as f:
    here = os.path.dirname(os.path.abspath(__file__))
    f.write(f'#!/bin/sh\nexec "{sys.executable}" "{here}/validating_optrackd.py" "$@"\n')
os.chmod(wrapper, 0o755)
env = dict(os.environ, OPTRACK_CONTRACT_OPTRACKD=optrackd, OPTRACK_CONTRACT_REPORT=report,
           OPTRACK_TEST_OPTRACKD=wrapper)
rc = subprocess.call([a.replace("{optrackd}", wrapper) for a in command], env=env)
exchanges, bad = 0, []
for path in sorted(glob.glob(os.path.join(report, "*.jsonl"))):
    for line in open(path):
        x = json.loads(line)
        exchanges += 1
        if x["violations"]:
            bad.append(x)
for x in bad:
    print(f"MISMATCH {x['method']} {x['target']} {x['status']}:")
    for v in x["violations"]:
        print(f"    {v}")
print(f"contract: {exchanges} exchanges checked against api/openapi.yaml, {len(bad)} with mismatches")
if rc != 0:
    print(f"contract: the test itself failed (exit {rc})")
ok = rc == 0 and not bad and exchanges > 0
print(f"{1 if ok else 0} passed, {0 if ok else 1} failed")
sys.exit(0 if ok else 1)
