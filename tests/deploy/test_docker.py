"""The container image and the compose stack, built and run for real.

No registry of container images is needed: the image is built the offline way (docs/DEPLOY.md)
on a Debian base made here (docker/local-base.sh: debootstrap, cached under
~/.cache/glsl-grader-docker) from a wheelhouse made here (docker/wheelhouse.sh), and the compose
stack runs on the same local images, Redis being Debian's redis-server (docker/redis/Dockerfile).

The test needs root, the Docker engine (docker.io), debootstrap and docker-compose; make test
installs them (scripts/system-deps.sh). Where no engine answers, it starts its own dockerd (overlay2
storage where the kernel allows, else vfs; no bridge and no iptables rules: every container here
runs with --network none or on the host's loopback), with its data under /var/lib/glsl-grader-docker
so the build cache outlives the run, and stops it at the end. Without root, a docker binary or a daemon, it is skipped, saying why.
Timings of the expensive steps go to ~/.cache/glsl-grader-docker/timings.json.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import subprocess
import time
import uuid
from pathlib import Path

import httpx
import pytest

ROOT = Path(__file__).resolve().parents[2]
REFERENCE = ROOT / "reference_shaders" / "ggsample09" / "reference.frag"
CACHE = Path(os.environ.get("GRADER_DOCKER_CACHE", Path.home() / ".cache" / "glsl-grader-docker"))
DATA_ROOT = Path(os.environ.get("GRADER_DOCKERD_ROOT", "/var/lib/glsl-grader-docker"))
RUN_DIR = Path("/run/glsl-grader-docker")
BASE = "local/bookworm:base"
IMAGE = "glsl-grader:docker-test"
DEPS_IMAGE = "glsl-grader:docker-test-deps"  # the dependencies' stage, tagged so that pruning keeps it
GPU_IMAGE = "glsl-grader:docker-test-gpu"
MAX_IMAGE_BYTES = 1_100_000_000  # measured 948 MB on the Debian base: Mesa/LLVM 270 MB, the venv 560 MB

pytestmark = pytest.mark.docker
TIMINGS: dict[str, float | str] = {}


def _run(cmd: list, env: dict, *, timeout: float = 600, check: bool = True, what: str = "") -> subprocess.CompletedProcess:
    proc = subprocess.run([str(c) for c in cmd], env=env, capture_output=True, text=True, timeout=timeout)
    if check and proc.returncode != 0:
        pytest.fail(f"{what or cmd[:3]} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-4000:]}")
    return proc


def _timed(name: str, cmd: list, env: dict, **kw) -> subprocess.CompletedProcess:
    start = time.monotonic()
    proc = _run(cmd, env, what=name, **kw)
    TIMINGS[name] = round(time.monotonic() - start, 1)
    return proc


def _engine_answers(env: dict) -> bool:
    try:
        return subprocess.run(["docker", "version", "--format", "{{.Server.Version}}"], env=env, capture_output=True,
                              timeout=20).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# --- the engine, the base image, the wheelhouse, the images ------------------------------------


@pytest.fixture(scope="module")
def docker_env():
    """Environment for docker commands: an engine that already answers, else a dockerd started here."""
    if os.geteuid() != 0:
        pytest.skip("the image tests need root (they start dockerd and debootstrap a base image)")
    missing = [tool for tool in ("docker", "dockerd", "debootstrap") if shutil.which(tool) is None]
    if missing:
        pytest.skip(f"not installed: {', '.join(missing)} (scripts/system-deps.sh installs docker.io and debootstrap)")
    env = dict(os.environ)
    if _engine_answers(env):  # the machine's own engine (DOCKER_HOST or the default socket): use it, leave it running
        yield env
        return
    sock = RUN_DIR / "docker.sock"
    env["DOCKER_HOST"] = f"unix://{sock}"
    if _engine_answers(env):  # one this test started in a session that was cut short
        yield env
        return
    RUN_DIR.mkdir(parents=True, exist_ok=True)
    DATA_ROOT.mkdir(parents=True, exist_ok=True)
    log_path = DATA_ROOT / "dockerd.log"
    start = time.monotonic()
    # dockerd picks overlay2 where the kernel and file system allow it, else vfs (slow, but anywhere);
    # a data root keeps the driver it was made with
    driver = os.environ.get("GRADER_DOCKER_STORAGE_DRIVER")
    with log_path.open("w") as log:
        proc = subprocess.Popen(
            ["dockerd", "--host", f"unix://{sock}", "--data-root", DATA_ROOT / "root", "--exec-root", RUN_DIR / "exec",
             "--pidfile", RUN_DIR / "dockerd.pid", *(["--storage-driver", driver] if driver else []),
             # containers run with --network none or on the host's loopback: no bridge, no NAT rules
             "--bridge", "none", "--iptables=false", "--ip-forward=false", "--ip-masq=false"],
            stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while not _engine_answers(env):
            if proc.poll() is not None or time.monotonic() > deadline:
                lines = log_path.read_text(errors="replace").splitlines()
                why = [ln for ln in lines if "level=error" in ln or "level=fatal" in ln or ln.startswith("failed")][-3:] or lines[-3:]
                pytest.skip(f"dockerd could not be started (exit {proc.poll()}; log {log_path}): " + " | ".join(why))
            time.sleep(0.5)
        TIMINGS["dockerd start"] = round(time.monotonic() - start, 1)
        TIMINGS["storage driver"] = _run(["docker", "info", "--format", "{{.Driver}}"], env).stdout.strip()
        yield env
    finally:
        stop = time.monotonic()
        proc.terminate()
        try:
            proc.wait(60)
            TIMINGS["dockerd stop"] = round(time.monotonic() - stop, 1)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)


@pytest.fixture(scope="module")
def _wheelhouse_job(docker_env):
    """docker/wheelhouse.sh, started first and left running in the background: it needs neither the
    engine nor the base image, so it is made while the base image is (debootstrap on a fresh
    machine), not after it. The wheels land in a fresh folder inside the build context
    (wheelhouse/ is in .dockerignore's allowlist)."""
    # the wheels must suit the image's Python to its patch release (environment markers): on a
    # Debian bookworm host, /usr/bin/python3 is the base's own Python 3.11.2
    version = subprocess.run(["/usr/bin/python3", "-c", "import sys; print('%d.%d' % sys.version_info[:2])"],
                             capture_output=True, text=True).stdout.strip() if Path("/usr/bin/python3").is_file() else ""
    if version != "3.11":
        pytest.skip(f"the wheelhouse is built with Debian bookworm's /usr/bin/python3 (3.11); this host's is {version or 'missing'}")
    for stale in (ROOT / "wheelhouse").glob("docker-test-*"):
        shutil.rmtree(stale, ignore_errors=True)
    folder = ROOT / "wheelhouse" / f"docker-test-{uuid.uuid4().hex[:8]}"
    CACHE.mkdir(parents=True, exist_ok=True)
    log = CACHE / "wheelhouse.log"  # a file, not a pipe (nobody reads it while the base image is made), outside the build context
    with log.open("w") as out:
        proc = subprocess.Popen([ROOT / "docker" / "wheelhouse.sh", folder, "/usr/bin/python3"], env=docker_env,
                                stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    job = {"folder": folder, "proc": proc, "log": log, "start": time.monotonic()}
    try:
        yield job
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, 9)
            proc.wait(10)
        shutil.rmtree(folder, ignore_errors=True)
        try:
            (ROOT / "wheelhouse").rmdir()
        except OSError:
            pass


@pytest.fixture(scope="module")
def base_image(docker_env, _wheelhouse_job):
    """local/bookworm:base, made from the cached debootstrap tarball (or by debootstrap on a fresh machine)."""
    _timed("local base image", [ROOT / "docker" / "local-base.sh", BASE], docker_env, timeout=900)
    return BASE


@pytest.fixture(scope="module")
def wheelhouse(_wheelhouse_job):
    """The wheelhouse started by _wheelhouse_job, waited for (its path relative to the build context)."""
    job = _wheelhouse_job
    try:
        code = job["proc"].wait(900)
    except subprocess.TimeoutExpired:
        pytest.fail("docker/wheelhouse.sh did not finish in 900 s")
    TIMINGS["wheelhouse (beside the base image)"] = round(time.monotonic() - job["start"], 1)
    if code != 0:
        pytest.fail(f"wheelhouse failed ({code}):\n{job['log'].read_text(errors='replace')[-4000:]}")
    return job["folder"].relative_to(ROOT)


def _build(target: str, tag: str, base: str, wheels: Path, env: dict) -> str:
    proc = _timed(f"image build ({target})",
                  ["docker", "build", "--network", "host", "--build-arg", f"BASE_IMAGE={base}",
                   "--build-arg", f"WHEELHOUSE={wheels}", "--target", target, "-t", tag, ROOT], env, timeout=1800)
    CACHE.mkdir(parents=True, exist_ok=True)
    (CACHE / f"build-{target}.log").write_text(proc.stdout + proc.stderr)
    return tag


@pytest.fixture(scope="module")
def image(docker_env, base_image, wheelhouse):
    # The Dockerfile's `deps` stage (the dependencies installed into /opt/venv) is built and tagged
    # first: Docker's cache reuses it while pyproject.toml and the dependencies' wheels are the same
    # (the wheelhouse's are, byte for byte, from one run to the next), so a run after a change to
    # the grader reinstalls the grader alone; untagged, the pruning below would drop it.
    _build("deps", DEPS_IMAGE, base_image, wheelhouse, docker_env)
    yield _build("base", IMAGE, base_image, wheelhouse, docker_env)
    if docker_env.get("DOCKER_HOST") == f"unix://{RUN_DIR / 'docker.sock'}":
        # our own engine: drop the untagged build stages (vfs keeps a full copy of each layer); the
        # next run's `wheels` and `build` stages cannot reuse them anyway, its wheelhouse is new
        start = time.monotonic()
        _run(["docker", "image", "prune", "-f"], docker_env, check=False)
        TIMINGS["prune build stages"] = round(time.monotonic() - start, 1)


@pytest.fixture(scope="module")
def gpu_image(docker_env, base_image, wheelhouse, image):
    return _build("gpu", GPU_IMAGE, base_image, wheelhouse, docker_env)


@pytest.fixture(scope="module", autouse=True)
def _write_timings():
    yield
    if TIMINGS:
        CACHE.mkdir(parents=True, exist_ok=True)
        (CACHE / "timings.json").write_text(json.dumps(TIMINGS, indent=1) + "\n")


# --- the image -------------------------------------------------------------------------------


def _in_image(env: dict, tag: str, *cmd: str, mounts: tuple[str, ...] = (), check: bool = True) -> subprocess.CompletedProcess:
    vols = [arg for m in mounts for arg in ("-v", m)]
    return _run(["docker", "run", "--rm", "--network", "none", "-e", "COLUMNS=200", *vols, tag, *cmd], env, check=check,
                what=" ".join(cmd[:3]), timeout=300)


def test_the_image_grades_the_reference_100_without_a_network(docker_env, image):
    proc = _in_image(docker_env, image, "grader", "grade", "/work/ggsample09.frag", "--json",
                     mounts=(f"{REFERENCE}:/work/ggsample09.frag:ro",))
    result = json.loads(proc.stdout)
    assert (result["status"], result["score"], result["assets"]) == ("graded", 100.0, "builtin"), proc.stdout[:500]


def test_the_image_lists_every_assignment(docker_env, image):
    names = sorted(p.parent.name for p in (ROOT / "reference_shaders").glob("*/assignment.toml"))
    assert len(names) >= 8
    listed = _in_image(docker_env, image, "grader", "assignment", "list").stdout
    rows = {m.group(1) for m in re.finditer(r"^\W*(\w[\w-]*)\s*│", listed, re.M)}
    assert set(names) <= rows, (names, listed)


def test_the_image_is_small_and_runs_as_a_user(docker_env, image):
    info = json.loads(_run(["docker", "image", "inspect", image], docker_env).stdout)[0]
    assert info["Config"]["User"] == "grader"
    assert info["Size"] < MAX_IMAGE_BYTES, f"image is {info['Size'] / 1e6:.0f} MB"
    assert "/opt/venv/bin" in next(e for e in info["Config"]["Env"] if e.startswith("PATH="))
    assert not any(e.startswith(("__EGL_VENDOR", "NVIDIA_")) for e in info["Config"]["Env"])  # Mesa's EGL: renders on any CPU
    probe = ("id -u; for t in gcc cc c++ make ld; do command -v $t && echo HAS:$t; done; "
             "python -c 'import pytest' 2>/dev/null && echo HAS:pytest; python -c 'import playwright' 2>/dev/null && echo HAS:playwright; "
             "test -e /src && echo HAS:/src; python -c 'import celery, grader; print(grader.__file__)'")
    out = _in_image(docker_env, image, "sh", "-c", probe).stdout.split()
    assert out[0] != "0"  # not root
    assert not [w for w in out if w.startswith("HAS:")], out  # no compiler, no test dependency, no build context
    assert out[-1].startswith("/opt/venv/lib/python3.11/site-packages/grader/")


def test_the_gpu_target_builds(docker_env, gpu_image):
    info = json.loads(_run(["docker", "image", "inspect", gpu_image], docker_env).stdout)[0]
    env = dict(e.split("=", 1) for e in info["Config"]["Env"])
    assert env["__EGL_VENDOR_LIBRARY_FILENAMES"].endswith("/10_nvidia.json")  # NVIDIA's EGL only, no silent llvmpipe
    assert "graphics" in env["NVIDIA_DRIVER_CAPABILITIES"] and info["Config"]["User"] == "grader"
    vendor = _in_image(docker_env, gpu_image, "cat", env["__EGL_VENDOR_LIBRARY_FILENAMES"]).stdout
    assert json.loads(vendor)["ICD"]["library_path"].startswith("libEGL_nvidia")


def test_the_gpu_image_grades_on_a_gpu(docker_env, gpu_image):
    runtimes = _run(["docker", "info", "--format", "{{json .Runtimes}}"], docker_env).stdout
    if "nvidia" not in runtimes or shutil.which("nvidia-smi") is None:
        pytest.skip("needs an NVIDIA GPU and the NVIDIA container runtime")
    proc = _run(["docker", "run", "--rm", "--network", "none", "--runtime", "nvidia", "--gpus", "all",
                 "-v", f"{REFERENCE}:/work/ggsample09.frag:ro", gpu_image, "grader", "grade", "/work/ggsample09.frag", "--json"],
                docker_env, timeout=300)
    result = json.loads(proc.stdout)
    assert (result["status"], result["score"]) == ("graded", 100.0)


# --- the compose stack -----------------------------------------------------------------------


def _compose_cmd(env: dict) -> list[str]:
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    if _run(["docker", "compose", "version"], env, check=False).returncode == 0:
        return ["docker", "compose"]
    pytest.skip("no docker compose client (scripts/system-deps.sh installs docker-compose)")


def _course_assets() -> Path | None:
    for cand in (os.environ.get("GRADER_TEST_ASSETS"), ROOT.parent / "shared" / "ggsample09"):
        if cand and (Path(cand) / "color.tga").is_file():
            return Path(cand).resolve()
    return None


def _hostnet_override(redis_port: int, api_port: int, assets: Path, course: bool) -> str:
    """Every service on the host's network, on loopback ports: this engine has no bridge."""
    env = (f'      GRADER_BROKER_URL: "redis://127.0.0.1:{redis_port}/0"\n'
           f'      GRADER_TIMEOUT: "20"\n'
           f'      GRADER_VISIBILITY_TIMEOUT: "15"\n'  # a dead worker's task is handed out again after 15 s
           f'      GRADER_ASSETS: "{"/assets" if course else ""}"\n')
    ready = f"import urllib.request; urllib.request.urlopen('http://127.0.0.1:{api_port}/readyz')"
    return f"""services:
  redis:
    network_mode: host
    command: ["redis-server", "--bind", "127.0.0.1", "--port", "{redis_port}", "--appendonly", "yes", "--dir", "/data"]
    healthcheck: {{test: ["CMD", "redis-cli", "-p", "{redis_port}", "ping"], interval: 1s, timeout: 5s, retries: 60}}
  api:
    network_mode: host
    command: ["grader", "serve", "--host", "127.0.0.1", "--port", "{api_port}"]
    environment:
{env}    volumes: ["{assets}:/assets:ro"]
    healthcheck: {{test: ["CMD", "python", "-c", "{ready}"], interval: 2s}}
  worker:
    network_mode: host
    environment:
{env}    volumes: ["{assets}:/assets:ro"]
networks:
  default: {{external: true, name: host}}  # compose makes no bridge network of its own
"""


def _drop_ports(config: str) -> str:
    """The merged configuration without `ports:` (host networking publishes nothing; docker-compose
    1.x refuses both, and has no `!reset` to remove a key in an override)."""
    out, skip_deeper = [], None
    for line in config.splitlines():
        indent = len(line) - len(line.lstrip())
        if skip_deeper is not None:
            if line.strip() and (indent > skip_deeper or (indent == skip_deeper and line.lstrip().startswith("- "))):
                continue
            skip_deeper = None
        if line.strip() == "ports:":
            skip_deeper = indent
            continue
        out.append(line)
    return "\n".join(out) + "\n"


class Stack:
    def __init__(self, env: dict, folder: Path):
        self.env = env
        self.project = f"gradertest{os.getpid()}"
        self.redis_port, self.api_port = _free_port(), _free_port()
        course = _course_assets()
        assets = course or folder / "no-assets"
        assets.mkdir(exist_ok=True)
        self.override = folder / "hostnet.yml"
        self.override.write_text(_hostnet_override(self.redis_port, self.api_port, assets, course is not None))
        self.compose = _compose_cmd(env)
        self.files = ["-f", ROOT / "docker-compose.yml", "-f", ROOT / "docker" / "compose.offline.yml", "-f", self.override]
        merged = _run([*self.compose, "-p", self.project, *self.files, "config"], env, what="compose config").stdout
        self.merged = folder / "compose.yml"
        self.merged.write_text(_drop_ports(merged))
        self.url = f"http://127.0.0.1:{self.api_port}"

    def __call__(self, *args, timeout: float = 600, check: bool = True) -> subprocess.CompletedProcess:
        return _run([*self.compose, "-p", self.project, "-f", self.merged, *args], self.env, timeout=timeout, check=check,
                    what=f"compose {' '.join(map(str, args[:2]))}")

    def up(self, label: str) -> None:
        start = time.monotonic()
        self("up", "-d", "--no-build", "--scale", "worker=2")
        deadline = time.monotonic() + 240
        while True:
            try:
                if httpx.get(f"{self.url}/readyz", timeout=5).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                pytest.fail(f"the api did not become ready:\n{self('logs', '--tail', '50', check=False).stdout[-5000:]}")
            time.sleep(0.25)
        TIMINGS[label] = round(time.monotonic() - start, 1)

    def workers(self) -> list[str]:
        return self("ps", "-q", "worker").stdout.split()

    def logs(self, container: str) -> str:
        proc = _run(["docker", "logs", container], self.env, check=False)
        return proc.stdout + proc.stderr


def _wait_done(client: httpx.Client, sid: str, timeout: float) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        body = client.get(f"/api/v1/submissions/{sid}").json()
        if body["state"] == "done":
            return body
        time.sleep(0.1)
    pytest.fail(f"submission {sid} not done in {timeout:g} s: {body}")


def _finished(log: str, task: str) -> list[str]:
    """Celery's log lines saying that a task of this submission ended (succeeded or failed)."""
    return [line for line in log.splitlines() if task in line and ("succeeded" in line or "raised" in line)]


def _slow_reference() -> bytes:
    """A correct shader that shades for about 4.6 CPU seconds (2.4 s on two cores, measured on this
    VM; 4000 iterations took 1.1 s since the hidden cases are half size, which the kill below,
    1 s after the worker logs receiving it, sometimes missed): still 100, within the 10 CPU s
    budget, and long enough to kill its worker."""
    text = REFERENCE.read_text()
    line = "  fc = texture(color, tc)"
    assert text.count(line) == 1
    return text.replace(line, "  float x = tc.x;\n  for (int i = 0; i < 9000; ++i) x = fract(x * 1.0001 + 0.1);\n"
                              "  fc = (1.0 + 1e-6 * x) * texture(color, tc)").encode()


@pytest.fixture(scope="module")
def redis_image(docker_env, base_image, tmp_path_factory):
    stack = Stack(docker_env, tmp_path_factory.mktemp("compose-build"))
    start = time.monotonic()
    stack("build", "redis")  # compose.offline.yml's build: Debian's redis-server on the local base
    TIMINGS["redis image build"] = round(time.monotonic() - start, 1)


def test_the_compose_stack_grades_survives_a_killed_worker_and_keeps_its_data(docker_env, image, redis_image, tmp_path):
    env = {**docker_env, "GRADER_IMAGE": image}
    stack = Stack(env, tmp_path)
    start = time.monotonic()
    try:
        stack.up("compose up (first)")
        workers = stack.workers()
        assert len(workers) == 2
        token = stack("exec", "-T", "api", "grader", "token", "create", "--instructor", "--data", "/data").stdout.strip().splitlines()[-1]
        with httpx.Client(base_url=stack.url, headers={"Authorization": f"Bearer {token}"}, timeout=60) as c:
            # an upload through the API, graded by a worker
            r = c.post("/api/v1/assignments/ggsample09/submissions?wait=true", content=REFERENCE.read_bytes())
            assert r.status_code in (200, 202), r.text
            first = _wait_done(c, r.json()["id"], 240)
            TIMINGS["token and first grade"] = round(time.monotonic() - start - TIMINGS["compose up (first)"], 1)
            assert (first["status"], first["score"]) == ("graded", 100.0), first

            # a worker killed while it grades: the submission still finishes, once, with its score
            r = c.post("/api/v1/assignments/ggsample09/submissions", content=_slow_reference())
            assert r.status_code in (200, 202), r.text
            sid = r.json()["id"]
            received = f"grader.grade[{sid}-"
            deadline = time.monotonic() + 120
            victim = None
            while victim is None:
                victim = next((w for w in workers if received in stack.logs(w)), None)
                assert time.monotonic() < deadline, "no worker took the slow submission"
                time.sleep(0.2)
            time.sleep(1.0)  # it is shading now (about 2.4 s on two cores)
            assert not _finished(stack.logs(victim), received), "the slow submission was done before the kill"
            _run(["docker", "kill", victim], env)
            killed_at = time.monotonic()
            slow = _wait_done(c, sid, 180)
            TIMINGS["redelivery after the kill"] = round(time.monotonic() - killed_at, 1)
            assert (slow["status"], slow["score"]) == ("graded", 100.0), slow
            (survivor,) = [w for w in workers if w != victim]
            assert not _finished(stack.logs(victim), received)
            assert len(_finished(stack.logs(survivor), received)) == 1, stack.logs(survivor)[-3000:]  # graded once, there
            time.sleep(3)
            again = c.get(f"/api/v1/submissions/{sid}").json()
            assert (again["state"], again["score"], again["finished_at"]) == ("done", 100.0, slow["finished_at"])
            listed = [s["id"] for s in c.get("/api/v1/assignments/ggsample09/submissions").json()["submissions"]]
            assert sorted(listed) == sorted([first["id"], sid])

        for w in workers:  # every Celery process started its warm pool, on the one shared /cache volume
            assert "Traceback" not in stack.logs(w), stack.logs(w)[-4000:]

        # down keeps the data volume; the next up serves the earlier results
        down = time.monotonic()
        stack("down")
        TIMINGS["compose down"] = round(time.monotonic() - down, 1)
        volumes = _run(["docker", "volume", "ls", "--format", "{{.Name}}"], env).stdout.split()
        assert f"{stack.project}_grader-data" in volumes
        stack.up("compose up (second)")
        with httpx.Client(base_url=stack.url, headers={"Authorization": f"Bearer {token}"}, timeout=60) as c:
            for earlier in (first, slow):
                body = c.get(f"/api/v1/submissions/{earlier['id']}").json()
                assert (body["state"], body["score"], body["finished_at"]) == ("done", 100.0, earlier["finished_at"]), body
    finally:
        down = time.monotonic()
        stack("down", "-v", "--remove-orphans", check=False)
        TIMINGS["compose down -v"] = round(time.monotonic() - down, 1)
        TIMINGS["compose test"] = round(time.monotonic() - start, 1)
