"""A verdict is a function of the source, the assignment and the textures (issue 37).

Probe shaders that read texture units the course program never sets (the slide's sampler names
``dmap`` and ``nmap``, which read unit 0), the reference and the starter are graded through every
channel (``grader grade``, ``grader bulk``, the service's dispatcher on a warm pool) with a cold
and a warm reference cache and in both class orders, and must come back identical in everything
but timings. Before every texture the spec names was bound before every draw, ``dmap`` graded 100
right after the references were rendered (cold cache, or a class in one order) and 19.8 otherwise.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from grader.service.app import create_app
from grader.service.store import Store
from grader.settings import Settings
from tests.conftest import ROOT, shader

pytestmark = pytest.mark.egl

PROBES = {
    "dmap": shader("reference.frag").replace(b"sampler2D color;", b"sampler2D dmap;").replace(b"texture(color,", b"texture(dmap,"),
    "nmap": shader("reference.frag").replace(b"sampler2D normal;", b"sampler2D nmap;").replace(b"texture(normal,", b"texture(nmap,"),
    "reference": shader("reference.frag"),
    "starter": shader("starter.frag"),
}
UNSET = {"dmap": ("dmap", "color"), "nmap": ("nmap", "color")}  # the unset sampler, and the texture unit 0 holds
TIMINGS = {"elapsed_s", "notes", "note_texts"}  # how long it took, and the channel's own notes


def comparable(result: dict) -> dict:
    """A result without its timings: everything the grade is."""
    return {k: v for k, v in result.items() if k not in TIMINGS}


def _run(args: list[str], cache: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "GRADER_CACHE": str(cache)}
    env.pop("GRADER_ASSETS", None)
    return subprocess.run([sys.executable, "-m", "grader.cli", *args], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=600)


def _grade(path: Path, cache: Path, data: Path) -> dict:
    proc = _run(["grade", str(path), "--json", "--data", str(data)], cache)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout)


def _bulk(folder: Path, out: Path, cache: Path, data: Path) -> dict[str, dict]:
    """One class on one worker (so each probe is graded right after the one before it)."""
    proc = _run(["bulk", str(folder), "--out", str(out), "--jobs", "1", "--data", str(data)], cache)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return {p.stem.split("_", 1)[1]: json.loads(p.read_text()) for p in (out / "json").glob("*.json")}


def _class(folder: Path, order: list[str]) -> Path:
    folder.mkdir()
    for i, name in enumerate(order):  # the file names set the order the class is graded in
        (folder / f"{i:02d}_{name}.frag").write_bytes(PROBES[name])
    return folder


def _service(pool, data: Path, order: list[str]) -> dict[str, dict]:
    """Uploads through the API of an in-process app whose dispatcher grades on ``pool``."""
    settings = Settings(data_dir=data, rate_limit=0, rate_limit_total=0)
    store = Store(data)
    token = store.issue_token(store.upsert_user("det", "Det", role="student"))
    store.close()
    out = {}
    with TestClient(create_app(settings, pool=pool)) as http:
        for name in order:
            r = http.post("/api/v1/assignments/ggsample09/submissions?wait=true", content=PROBES[name],
                          headers={"Authorization": f"Bearer {token}"})
            assert r.status_code == 200, r.text
            out[name] = r.json()["id"]
        store = http.app.state.store
        return {name: json.loads(store.get(sid).result_json) for name, sid in out.items()}


def test_a_verdict_depends_on_the_shader_alone_on_every_channel_cache_and_order(tmp_path, pool):
    order = list(PROBES)
    data = tmp_path / "data"
    data.mkdir()
    files = {}
    for name, src in PROBES.items():
        (tmp_path / name).mkdir()
        files[name] = tmp_path / name / "ggsample09.frag"
        files[name].write_bytes(src)
    cold = [tmp_path / f"cold-{k}" for k in range(3)]  # a fresh reference cache for each cold run
    with ThreadPoolExecutor(2) as ex:  # two CLI runs at a time (two cores)
        bulk_cold = ex.submit(_bulk, _class(tmp_path / "forward", order), tmp_path / "out-forward", cold[0], data)
        grade_cold = {n: ex.submit(_grade, files[n], cold[1 + k], data) for k, n in enumerate(UNSET)}
        bulk_forward = bulk_cold.result()
        warm = cold[0]  # the forward class filled it
        bulk_reverse = ex.submit(_bulk, _class(tmp_path / "reverse", order[::-1]), tmp_path / "out-reverse", warm, data)
        grade_warm = {n: ex.submit(_grade, files[n], warm, data) for n in UNSET}
        service_forward = _service(pool, tmp_path / "svc-forward", order)
        service_reverse = _service(pool, tmp_path / "svc-reverse", order[::-1])
        channels = {
            "bulk cold, forward": bulk_forward, "bulk warm, reverse": bulk_reverse.result(),
            "grade cold": {n: f.result() for n, f in grade_cold.items()},
            "grade warm": {n: f.result() for n, f in grade_warm.items()},
            "service, forward": service_forward, "service, reverse": service_reverse,
        }
    first = channels["service, forward"]
    assert (first["reference"]["status"], first["reference"]["score"]) == ("graded", 100.0)
    assert (first["dmap"]["status"], first["dmap"]["score"]) == ("graded", 100.0)  # unit 0 holds the colour map
    assert first["nmap"]["status"] == "graded" and first["nmap"]["score"] < 50  # the colour map as normals
    for channel, results in channels.items():
        for name, result in results.items():
            assert comparable(result) == comparable(first[name]), (channel, name)
    for name, (sampler, texture) in UNSET.items():
        msg = (f"Uniform `{sampler}` is not set by the course program: as a sampler it reads texture unit 0 "
               f"(`{texture}`).")
        for channel, results in channels.items():
            assert msg in [f["message"] for f in results[name]["findings"]], (channel, name)
