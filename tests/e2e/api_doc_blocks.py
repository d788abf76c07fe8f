#!/usr/bin/env python3
"""Runs the curl examples of docs/api.md in the order they stand against a fresh optrackd, as a
reader would paste them one after the other, and checks that they work together: the shell
exits 0, every id a block sets (PATH_ID, OPT_ID, IDENT_ID, TRACK_ID, ...) is a job or path id,
and every figure the plot block saves is an SVG, not an error body.

The blocks are the ```sh fences from the "## Examples" section up to and including the plots
(the later fences set up the contract tools and are run by tests/contract). They run with
`bash -eu` (as pasted: no pipefail) in a scratch folder holding a link to reference/, with BASE
pointing at the server.
usage: api_doc_blocks.py OPTRACKD REPO_ROOT
"""
import os
import re
import subprocess
import sys

from doc_server import doc_server

optrackd, root = sys.argv[1:3]
root = os.path.abspath(root)
doc = open(os.path.join(root, "docs", "api.md"), encoding="utf-8").read()
blocks = re.findall(r"```sh\n(.*?)```", doc, re.S)
# Up to the plots block (it saves the figures); the tool set-up blocks after it are not API calls.
last = next(i for i, b in enumerate(blocks) if ".svg\" >" in b)
script = "\n".join(blocks[: last + 1])
ids = sorted(set(re.findall(r"^\s*([A-Z_]+_ID)=", script, re.M)))
assert {"OPT_ID", "IDENT_ID", "TRACK_ID"} <= set(ids), ids
check = "".join(
    f'[[ ${v} =~ ^[0-9a-f]{{8}}-[0-9a-f-]{{27}}$ ]] || {{ echo "{v} is \\"${v}\\""; exit 3; }}\n' for v in ids)

with doc_server(optrackd, root) as (tmp, base):
    run = subprocess.run(["bash", "-eu", "-c", script + "\n" + check], cwd=tmp,
                         env=dict(os.environ, BASE=base), stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, timeout=400)
    print(run.stdout[-4000:], end="")
    assert run.returncode == 0, f"the examples failed (exit {run.returncode})"
    svgs = sorted(f for f in os.listdir(tmp) if f.endswith(".svg"))
    assert len(svgs) >= 8, svgs
    for f in svgs:
        head = open(os.path.join(tmp, f), "rb").read(200)
        assert head.lstrip().startswith((b"<svg", b"<?xml")), f"{f} is not an SVG: {head[:120]!r}"
    print(f"api.md: {len(blocks[: last + 1])} blocks, ids {', '.join(ids)}, {len(svgs)} figures: ok")
