"""docker-compose.yml is valid wherever a compose client exists (no engine runs here)."""

import os
import re
import shutil
import subprocess

import pytest

from tests.conftest import ROOT


def _compose() -> list[str] | None:
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    if shutil.which("docker") and subprocess.run(["docker", "compose", "version"], capture_output=True).returncode == 0:
        return ["docker", "compose"]
    return None


@pytest.mark.skipif(_compose() is None, reason="no docker compose client")
def test_compose_config_validates_with_gpu_profile():
    cmd = _compose()
    plain = subprocess.run([*cmd, "config", "--services"], cwd=ROOT, capture_output=True, text=True)
    assert plain.returncode == 0, plain.stderr
    assert {"redis", "api", "worker"} <= set(plain.stdout.split())
    gpu = subprocess.run([*cmd, "--profile", "gpu", "config"], cwd=ROOT, capture_output=True, text=True)
    assert gpu.returncode == 0, gpu.stderr
    assert "gpu-worker" in gpu.stdout and "graphics" in gpu.stdout and "nvidia" in gpu.stdout
    gpu_block = gpu.stdout.split("  gpu-worker:")[1].split("\n  redis:")[0]
    assert "profiles:" in gpu_block and "- gpu" in gpu_block  # only started with --profile gpu
    # the worker can be scaled: no fixed container name or host port
    worker = gpu.stdout.split("  worker:")[1].split("\n  ", 1)[0] if "  worker:" in gpu.stdout else ""
    assert "container_name" not in worker
    # the shader cache lives on a volume, not in the container (short or long volume syntax)
    assert "shader-cache:/cache" in gpu.stdout or "target: /cache" in gpu.stdout


@pytest.mark.skipif(_compose() is None, reason="no docker compose client")
def test_the_offline_override_needs_no_registry():
    """docker/compose.offline.yml: every image built here, from the local base and the wheelhouse
    (tests/deploy/test_docker.py runs it for real)."""
    cmd = [*_compose(), "-f", "docker-compose.yml", "-f", "docker/compose.offline.yml", "--profile", "gpu", "config"]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env={**os.environ, "BASE_IMAGE": "", "WHEELHOUSE": ""})
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "redis:7-alpine" not in out and "image: local/grader-redis" in out
    services = re.split(r"\n(?=\S)", out.split("services:\n", 1)[1], maxsplit=1)[0]  # up to the next top-level key
    blocks = {}
    for chunk in re.split(r"\n(?=  \S)", "\n" + services):
        if chunk.strip():
            head, _, body = chunk.strip("\n").partition("\n")
            blocks[head.strip().rstrip(":")] = body
    assert set(blocks) == {"redis", "api", "worker", "gpu-worker"}, set(blocks)
    for name, block in blocks.items():
        assert "BASE_IMAGE: local/bookworm:base" in block and "network: host" in block, (name, block)
    for name in ("api", "worker", "gpu-worker"):
        assert "WHEELHOUSE: wheelhouse" in blocks[name]
    assert "target: base" in blocks["api"] and "target: base" in blocks["worker"] and "target: gpu" in blocks["gpu-worker"]
    assert (ROOT / "docker" / "redis" / "Dockerfile").is_file()
