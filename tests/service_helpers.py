"""A real `grader serve` on loopback, for the service tests (and a real HTTP listener that records what it gets)."""

from __future__ import annotations

import http.server
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx

from .conftest import ROOT


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def cli(*args: str, data: Path) -> str:
    proc = subprocess.run([sys.executable, "-m", "grader.cli", *args, "--data", str(data)], cwd=ROOT,
                          capture_output=True, text=True, check=True)
    return proc.stdout


def new_token(*args: str, data: Path) -> str:
    """The token ``grader token create ARGS`` prints on its last line (the contract scripts rely on)."""
    return cli("token", "create", *args, data=data).strip().splitlines()[-1]


class Server:
    def __init__(self, data: Path, cpus: set[int] | None = None, **env: str):
        """``cpus``: the cores the server and its workers may run on (all: None)."""
        self.data = data
        self.cpus = cpus
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.env = {**os.environ, "GRADER_WORKERS": "2", "GRADER_TIMEOUT": "3", **env}
        self.env.pop("GRADER_ASSETS", None)
        self.proc: subprocess.Popen | None = None
        self.log = data.parent / f"server-{self.port}.log"  # its stderr: a pipe nobody reads could fill and stall it

    def log_tail(self, n: int = 4000) -> str:
        return self.log.read_text(errors="replace")[-n:] if self.log.exists() else ""

    def spawn(self) -> Server:
        """Start the process without waiting for it (the start-up tests talk to it meanwhile)."""
        with open(self.log, "ab") as log:
            self.proc = subprocess.Popen([sys.executable, "-m", "grader.cli", "serve", "--port", str(self.port),
                                          "--data", str(self.data)], cwd=ROOT, env=self.env,
                                         stdout=subprocess.DEVNULL, stderr=log, start_new_session=True,
                                         preexec_fn=self._pin if self.cpus else None)
        return self

    def _pin(self) -> None:
        assert self.cpus is not None
        os.sched_setaffinity(0, self.cpus)  # inherited by every worker the server spawns

    def start(self, ready_timeout: float = 90.0) -> Server:
        self.spawn()
        assert self.proc is not None
        deadline = time.time() + ready_timeout
        while time.time() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited: {self.log_tail(2000)}")
            try:
                if httpx.get(self.url + "/readyz", timeout=1).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.05)
        raise RuntimeError("server did not become ready")

    def kill9(self) -> None:
        assert self.proc is not None
        os.killpg(self.proc.pid, signal.SIGKILL)  # the server and every worker it spawned
        self.proc.wait(10)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.kill9()

    def client(self, token: str | None = None) -> httpx.Client:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        return httpx.Client(base_url=self.url, headers=headers, timeout=60)


def wait_done(c: httpx.Client, sid: str, timeout: float = 90) -> dict:
    """Poll a submission until it is graded; fail with its last state after ``timeout`` s."""
    deadline = time.time() + timeout
    body: dict = {}
    while time.time() < deadline:
        body = c.get(f"/api/v1/submissions/{sid}").json()
        if body["state"] == "done":
            return body
        time.sleep(0.1)
    raise AssertionError(f"{sid} not graded in {timeout} s: {body}")


class Listener:
    """A real HTTP server on another loopback port that records every request it gets (and answers
    204): what a foreign host would learn, the access token included."""

    def __init__(self, answer=None):
        self.requests: list[dict] = []
        listener = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def _any(self):
                size = int(self.headers.get("Content-Length") or 0)
                listener.requests.append({"method": self.command, "path": self.path, "headers": dict(self.headers),
                                          "body": self.rfile.read(size) if size else b""})
                status, headers = answer(self) if answer else (204, {})
                self.send_response(status)
                for k, v in headers.items():
                    self.send_header(k, v)
                self.send_header("Content-Length", "0")
                self.end_headers()

            do_GET = do_POST = do_PUT = _any

            def log_message(self, *args):
                pass

        self.server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.port = self.server.server_address[1]
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def close(self):
        self.server.shutdown()
        self.server.server_close()
