"""A fresh optrackd for running documentation examples (readme_blocks.py, api_doc_blocks.py):
a scratch folder holding a link to the repository's reference/ folder, the server on an
ephemeral loopback port with its database and log in that folder."""
import contextlib
import os
import subprocess
import tempfile


@contextlib.contextmanager
def doc_server(optrackd, root):
    """Yields (folder, base URL); the server is stopped and the folder removed afterwards."""
    with tempfile.TemporaryDirectory() as tmp:
        os.symlink(os.path.join(root, "reference"), os.path.join(tmp, "reference"))
        server = subprocess.Popen([optrackd, "--port", "0", "--db", os.path.join(tmp, "optrack.db")],
                                  stdout=subprocess.PIPE, stderr=open(os.path.join(tmp, "server.log"), "w"),
                                  text=True)
        try:
            line = server.stdout.readline()
            assert "listening on " in line, f"optrackd said {line!r}"
            yield tmp, line.strip().split("listening on ")[1]
        finally:
            server.terminate()
            server.wait(timeout=30)
