#!/usr/bin/env python3
"""optrackd behind a validating proxy, for tests: takes optrackd's own arguments, starts the real
optrackd (OPTRACK_CONTRACT_OPTRACKD) with them, and says "listening on http://127.0.0.1:PORT" for
a proxy of its own in front of it, so a test that starts optrackd and reads that line talks
through the proxy unchanged. Every exchange is forwarded as it is and checked against
api/openapi.yaml (tests/contract/contract.py); each is appended, checked, to
OPTRACK_CONTRACT_REPORT/<pid>.jsonl as it ends. SIGTERM and SIGINT go to optrackd (the exit
status is its own); the proxy dies with optrackd, optrackd with the proxy (PR_SET_PDEATHSIG).
"""
import ctypes
import http.client
import json
import os
import signal
import subprocess
import sys
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import contract  # noqa: E402

DOC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "api", "openapi.yaml")
CONTRACT = contract.load(DOC)
REPORT = open(os.path.join(os.environ["OPTRACK_CONTRACT_REPORT"], f"{os.getpid()}.jsonl"), "a")
REPORT_LOCK = threading.Lock()
UPSTREAM = None  # (host, port)


def record(x, violations):
    line = json.dumps({"method": x["method"], "target": x["target"][:200], "status": x["status"],
                       "violations": violations})
    with REPORT_LOCK:
        REPORT.write(line + "\n")
        REPORT.flush()


def die_with_parent():
    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


class Proxy(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"

    def log_message(self, *args):
        pass

    def read_body(self):
        if self.headers.get("Transfer-Encoding", "").lower() == "chunked":
            out = b""
            while True:
                size = int(self.rfile.readline().split(b";")[0].strip() or b"0", 16)
                if size == 0:
                    while self.rfile.readline() not in (b"\r\n", b"\n", b""):
                        pass
                    return out
                out += self.rfile.read(size)
                self.rfile.readline()
        n = int(self.headers.get("Content-Length") or 0)
        return self.rfile.read(n) if n else b""

    def forward(self):
        body = self.read_body()
        headers = {k: v for k, v in self.headers.items()
                   if k.lower() not in ("transfer-encoding", "content-length", "host")}
        if body or self.command in ("POST", "PUT", "PATCH"):
            headers["Content-Length"] = str(len(body))
        conn = http.client.HTTPConnection(*UPSTREAM, timeout=120)
        try:
            conn.request(self.command, self.path, body=body if body else None, headers=headers)
            resp = conn.getresponse()
        except OSError as e:
            self.send_error(502, f"upstream: {e}")
            return
        x = {"method": self.command, "target": self.path,
             "request_headers": {k.lower(): v for k, v in self.headers.items()},
             "request_body": body, "status": resp.status, "response_headers": resp.getheaders()}
        stream = contract.media_type(resp.getheader("Content-Type")) == "text/event-stream"
        self.send_response_only(resp.status, resp.reason)
        for k, v in resp.getheaders():
            if k.lower() not in ("transfer-encoding", "content-length"):
                self.send_header(k, v)
        complete = True
        if stream:
            self.send_header("Transfer-Encoding", "chunked")
            self.end_headers()
            received = b""
            try:
                while True:
                    line = resp.readline()
                    if not line:
                        break
                    received += line
                    self.wfile.write(b"%x\r\n%s\r\n" % (len(line), line))
                    self.wfile.flush()
                self.wfile.write(b"0\r\n\r\n")
            except OSError:
                complete = False  # the client left mid-stream: check what it was sent
            x["response_body"] = received
        else:
            data = resp.read() if self.command != "HEAD" else b""
            x["response_body"] = data
            if self.command == "HEAD":
                n = resp.getheader("Content-Length")
                if n is not None:
                    self.send_header("Content-Length", n)
            else:
                self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            try:
                self.wfile.write(data)
            except OSError:
                pass
        if resp.getheader("Connection", "").lower() == "close":
            self.close_connection = True
        conn.close()
        x["complete"] = complete
        record(x, CONTRACT.check(x))

    do_GET = do_POST = do_PUT = do_DELETE = do_PATCH = do_HEAD = do_OPTIONS = forward


def main():
    global UPSTREAM
    real = os.environ["OPTRACK_CONTRACT_OPTRACKD"]
    server = subprocess.Popen([real] + sys.argv[1:], stdout=subprocess.PIPE, text=True,
                              preexec_fn=die_with_parent)
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda s, f: server.send_signal(s))
    line = server.stdout.readline()
    if "listening on http://" not in line:
        sys.stdout.write(line)
        sys.exit(server.wait())
    host, port = line.strip().split("listening on http://")[1].rsplit(":", 1)
    UPSTREAM = (host, int(port))
    proxy = ThreadingHTTPServer(("127.0.0.1", 0), Proxy)
    proxy.daemon_threads = True
    threading.Thread(target=proxy.serve_forever, daemon=True).start()
    sys.stdout.write(line.replace(f"{host}:{port}", f"127.0.0.1:{proxy.server_address[1]}"))
    sys.stdout.flush()
    for rest in server.stdout:
        sys.stdout.write(rest)
        sys.stdout.flush()
    code = server.wait()
    if code < 0:  # killed by a signal: so is the proxy, for the test that started it
        signal.signal(-code, signal.SIG_DFL)
        os.kill(os.getpid(), -code)
    sys.exit(code)


if __name__ == "__main__":
    main()
