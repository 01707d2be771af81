"""docker-compose.yml is valid wherever a compose client exists (no engine runs here)."""

import shutil
import subprocess

import pytest

from .conftest import ROOT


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
