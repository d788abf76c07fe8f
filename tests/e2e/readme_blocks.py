#!/usr/bin/env python3
"""Runs a shell block of README.md exactly as it stands against a fresh optrackd, and checks
what it prints against the comments under its commands.

A block is the ```sh fence after a `<!-- run: NAME -->` line. Every comment line of the form
`#   TEXT` is one expected output line, in order: `…` stands for any text and `<NAME>` for an
id. The block runs with `bash -eu` (as pasted into a shell: no pipefail), in a scratch folder
holding a link to the repository's reference/ folder, with OPTRACK_URL pointing at the server.
Checks for the quickstart block also: the traverse time the README's text states equals the
served one and R2's exact time to 1e-5, `optrack optimise` on the same problem gives the same
time as the API, and the whole trajectory download ends at exactly that time.
usage: readme_blocks.py OPTRACKD OPTRACK_CLI REPO_ROOT BLOCK
"""
import json
import os
import re
import subprocess
import sys
import urllib.request

from doc_server import doc_server

optrackd, cli, root, block = sys.argv[1:5]
root = os.path.abspath(root)
readme = open(os.path.join(root, "README.md"), encoding="utf-8").read()
m = re.search(r"<!-- run: %s -->\n```sh\n(.*?)```" % re.escape(block), readme, re.S)
assert m, f"README.md has no block '{block}'"
script = m.group(1)


def pattern(line):
    parts = re.split(r"(…|<[A-Z_]+>)", line)
    out = ""
    for p in parts:
        if p == "…":
            out += ".*"
        elif re.fullmatch(r"<[A-Z_]+>", p or ""):
            out += "[0-9a-f-]{36}"
        else:
            out += re.escape(p)
    return re.compile(out + r"\Z")


expected = [l[4:] for l in script.splitlines() if l.startswith("#   ")]
assert expected, "the block shows no output"

with doc_server(optrackd, root) as (tmp, base):
    env = dict(os.environ, OPTRACK_URL=base)
    run = subprocess.run(["bash", "-eu", "-c", script], cwd=tmp, env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, timeout=240)
    actual = run.stdout.splitlines()
    print(run.stdout, end="")
    assert run.returncode == 0, f"the block failed (exit {run.returncode})"
    assert len(actual) == len(expected), f"{len(actual)} lines printed, the README shows {len(expected)}"
    for i, (a, e) in enumerate(zip(actual, expected), 1):
        assert pattern(e).match(a), f"line {i}: printed\n  {a}\nthe README shows\n  {e}"
    if block == "quickstart":
        job = json.loads(next(a for a in actual if a.startswith('{"state"')))
        served = job["summary"]["traverse_time_s"]
        stated = re.search(r"The traverse time is ([0-9.]+) s", readme).group(1)
        assert f"{served:.{len(stated.split('.')[1])}f}" == stated, (served, stated)
        ref = json.load(open(os.path.join(root, "reference", "R2.json")))["reference"]["traverse_time_s"]
        assert abs(served / ref - 1) < 1e-5, (served, ref)
        out = subprocess.run([cli, "optimise", "--problem", os.path.join(root, "reference", "R2.json")],
                             check=True, stdout=subprocess.PIPE, text=True).stdout
        assert json.loads(out)["traverse_time_s"] == served, (out, served)
        # The whole trajectory download: 4 ms samples from 0 to exactly T.
        job_id = re.search(r"202 /v1/jobs/([0-9a-f-]{36})", run.stdout).group(1)
        with urllib.request.urlopen(f"{base}/v1/optimisations/{job_id}/trajectory.csv?dt=0.004") as r:
            rows = r.read().decode().splitlines()[1:]
        t_last = float(rows[-1].split(",")[0])
        assert abs(t_last - served) < 1e-12, (t_last, served)
        assert len(rows) in (int(served / 0.004) + 1, int(served / 0.004) + 2), len(rows)
print(f"README block '{block}': {len(expected)} output lines as shown")
