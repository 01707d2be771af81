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

from grader.service.store import Store
from grader.settings import Settings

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
        self.env = {**os.environ, **SERVER_ENV, **env}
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


SERVER_ENV = {"GRADER_WORKERS": "2", "GRADER_TIMEOUT": "3"}  # what every test server runs with unless told otherwise
_ENV_LOCK = threading.Lock()


def settings_for(data: Path, **env: str) -> Settings:
    """The Settings a ``grader serve --data DATA`` would build with ``env`` (and the tests'
    defaults) in its environment: the same variables, read by the same Settings class."""
    import pytest

    with _ENV_LOCK, pytest.MonkeyPatch.context() as mp:
        mp.delenv("GRADER_ASSETS", raising=False)
        for key, value in {**SERVER_ENV, **env}.items():
            mp.setenv(key, value)
        return Settings(data_dir=data)


def roster(data: Path, n: int | list[tuple[str, str, str]], prefix: str = "s", name: str = "Student") -> dict[str, str]:
    """Students with their tokens, made by the library calls ``grader roster import`` makes
    (Store.roster_user, Store.issue_token): ``n`` rows of (student id, name, email), or ``n``
    students ``<prefix>0..``. The CLI's own contract is tested through the CLI in test_accounts."""
    rows = n if isinstance(n, list) else [(f"{prefix}{i}", f"{name} {i}", f"{prefix}{i}@example.org") for i in range(n)]
    store = Store(data)
    try:
        return {sid: store.issue_token(store.roster_user(sid, who, email)[0]) for sid, who, email in rows}
    finally:
        store.close()


def student_token(data: Path, student_id: str, name: str = "") -> str:
    """One student's token, as ``grader token create --student ID --name NAME`` makes it."""
    return roster(data, [(student_id, name, "")])[student_id]


def instructor_token(data: Path, student_id: str = "teacher") -> str:
    """An instructor's token, as ``grader token create --instructor`` makes it."""
    store = Store(data)
    try:
        return store.issue_token(store.roster_user(student_id, "Instructor", role="instructor")[0])
    finally:
        store.close()


def _same_folder(a: str | None, b: str | None) -> bool:
    return (a is None and b is None) or (a is not None and b is not None and Path(a).resolve() == Path(b).resolve())


class LiveApp:
    """The service's app on a loopback port, served by uvicorn with ``grader serve``'s options
    from a thread of this process, its dispatcher grading on a warm pool the test session
    already has: a real HTTP server and the real app, lifespan, store and LMS poster, without a
    process start or a pool of its own. ``Server`` stays for tests whose subject is the process
    (kill -9, start-up, a full disk, header timeouts, a locked database, its own workers)."""

    def __init__(self, data: Path, pool=None, **env: str):
        self.data = data
        self.settings = settings_for(data, **env)
        # a pool grades with its own textures: a course whose textures it does not have gets its own pool
        self.pool = pool if pool is not None and _same_folder(pool.config.assets, self.settings.assets) else None
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self._server = None
        self._thread: threading.Thread | None = None

    def start(self, ready_timeout: float = 90.0) -> LiveApp:
        import uvicorn

        from grader.service.app import create_app
        from grader.service.server import uvicorn_options

        config = uvicorn.Config(create_app(self.settings, pool=self.pool), host="127.0.0.1", port=self.port,
                                log_level="warning", **uvicorn_options(self.settings))
        self._server = uvicorn.Server(config)
        self._thread = threading.Thread(target=self._server.run, name=f"live-app-{self.port}", daemon=True)
        self._thread.start()
        deadline = time.time() + ready_timeout
        while time.time() < deadline:
            try:
                if httpx.get(self.url + "/readyz", timeout=1).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            if not self._thread.is_alive():
                raise RuntimeError("the app's server stopped while starting")
            time.sleep(0.05)
        raise RuntimeError("the app did not become ready")

    def stop(self) -> None:
        if self._server is not None:
            self._server.should_exit = True
        if self._thread is not None:
            self._thread.join(30)

    def log_tail(self, n: int = 4000) -> str:
        return "(in process: its log is the test's)"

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
