#!/usr/bin/env python3
"""Screenshots of every page, at a desktop's width (1280 px) and a phone's (390 px), in Japanese
and English, into docs/screenshots/ (``make screenshots``; run it again after a page changes, so
that the pictures in the docs show the pages as they are).

It starts a real ``grader serve`` on a fresh data directory with a demo roster, the course's
clock set by a clock file (GRADER_CLOCK_FILE) so that one upload is late, submits a good, a
partly wrong and a broken shader, sets a schedule, an extension and an override with the CLI,
and photographs the pages in Debian's Chromium through Playwright (the browser the tests use).

    python scripts/screenshots.py [--out docs/screenshots] [--lang ja --lang en] [--width 1280 --width 390]
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
from PIL import Image

ROOT = Path(__file__).resolve().parent.parent
SHADERS = ROOT / "reference_shaders" / "ggsample09"
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking"]
ROSTER = "student_id,name,email\ns1001,山田 花子,hanako@example.ac.jp\ns1002,Erin English,erin@example.ac.jp\n" \
         "s1003,佐藤 健,ken@example.ac.jp\ns1004,鈴木 一郎,ichiro@example.ac.jp\n"
BROKEN = (SHADERS / "reference.frag").read_text().replace("normalize(h)", "normalize(nm)")  # 'nm' undeclared


def grader(*args: str, data: Path, env: dict) -> str:
    """One CLI command on the demo's data directory; its standard output."""
    return subprocess.run([sys.executable, "-m", "grader.cli", *args, "--data", str(data)], cwd=ROOT, env=env,
                          capture_output=True, text=True, check=True).stdout


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(data: Path, env: dict) -> tuple[subprocess.Popen, str]:
    """``grader serve`` on a free loopback port, once it is ready."""
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "grader.cli", "serve", "--port", str(port), "--data", str(data)],
                            cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    url = f"http://127.0.0.1:{port}"
    deadline = time.time() + 120
    while time.time() < deadline:
        if proc.poll() is not None:
            raise SystemExit("the server exited before it was ready")
        try:
            if httpx.get(url + "/readyz", timeout=1).status_code == 200:
                return proc, url
        except httpx.HTTPError:
            pass
        time.sleep(0.3)
    raise SystemExit("the server did not become ready in 120 s")


def submit(url: str, token: str, source: bytes) -> str:
    r = httpx.post(f"{url}/api/v1/assignments/ggsample09/submissions?wait=true", content=source, timeout=180,
                   headers={"Authorization": f"Bearer {token}"})
    r.raise_for_status()
    return r.json()["id"]


def demo_term(data: Path, env: dict, clock: Path) -> tuple[dict[str, str], str]:
    """The roster's tokens and an instructor's; a schedule due the day before the late upload."""
    lines = grader("roster", "import", str(data / "roster.csv"), data=data, env=env).strip().splitlines()
    tokens = dict(line.split("\t") for line in lines if "\t" in line)
    teacher = grader("token", "create", "--instructor", data=data, env=env).strip().splitlines()[-1]
    grader("schedule", "set", "ggsample09", "--opens", "2027-01-08T09:00", "--due", "2027-01-15T23:59",
           "--late-penalty", "10", "--per", "day", "--late-floor", "50", "--reason", "as in the syllabus",
           data=data, env=env)
    return tokens, teacher


def demo_submissions(url: str, tokens: dict[str, str], clock: Path) -> dict[str, str]:
    """A good, a broken and a partly wrong submission (s1002's: an override will replace its
    grade), one 34 s late and one on time under an extension: the pages' ids for each."""
    ids = {}
    for when, student, kind, source in (
            ("2027-01-14T20:00:00+09:00", "s1001", "compile_error", BROKEN.encode()),
            ("2027-01-14T21:30:00+09:00", "s1001", "graded", (SHADERS / "reference.frag").read_bytes()),
            ("2027-01-15T10:00:00+09:00", "s1002", "partial",
             (SHADERS / "calibration" / "bad" / "b05_flipped_y.frag").read_bytes())):
        clock.write_text(when)  # one after the other: the latest is the good one
        ids[kind] = submit(url, tokens[student], source)
    clock.write_text("2027-01-15T23:59:34+09:00")  # 34 s after the class's due: 10 points off
    ids["late"] = submit(url, tokens["s1004"], (SHADERS / "reference.frag").read_bytes())
    clock.write_text("2027-01-16T12:00:00+09:00")  # late for the class, on time under s1003's extension
    ids["extension"] = submit(url, tokens["s1003"], (SHADERS / "reference.frag").read_bytes())
    clock.write_text("2027-01-17T09:00:00+09:00")
    return ids


def pages(ids: dict[str, str]) -> list[tuple[str, str, str]]:
    """(file name, who looks, path) of every page photographed."""
    return [("login", "", "/"), ("home", "student", "/"), ("result-graded", "student", f"/s/{ids['graded']}"),
            ("result-compile-error", "student", f"/s/{ids['compile_error']}"),
            ("instructor", "teacher", "/instructor?assignment=ggsample09"),
            ("instructor-student", "teacher", "/instructor/students/s1001?assignment=ggsample09"),
            ("instructor-submission", "teacher", f"/s/{ids['extension']}"),
            # issue 34: the grade that counts leads, in the late, extension and override cases, and
            # the upload form of a student whose due has passed
            ("result-late", "late", f"/s/{ids['late']}"), ("result-extension", "extension", f"/s/{ids['extension']}"),
            ("result-override", "override", f"/s/{ids['partial']}"), ("home-late", "late", "/")]


def photograph(url: str, tokens: dict[str, str], shots: list[tuple[str, str, str]], out: Path, langs: list[str],
               widths: list[int]) -> list[Path]:
    """Each page of ``shots`` in each language at each width, the whole page, once its pictures loaded."""
    from playwright.sync_api import sync_playwright

    saved = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        for lang in langs:
            for width in widths:
                sessions = {}
                for who in ("", *tokens):
                    context = browser.new_context(viewport={"width": width, "height": 900}, locale=lang,
                                                  extra_http_headers={"Accept-Language": lang})
                    page = context.new_page()
                    page.goto(url + "/")
                    if who:
                        page.fill("input[name=token]", tokens[who])
                        page.click("button[type=submit]")
                    sessions[who] = page
                for name, who, path in shots:
                    page = sessions[who]
                    page.goto(url + path)
                    page.wait_for_function("() => [...document.images].every(e => e.complete)", timeout=60_000)
                    target = out / f"{name}-{lang}-{width}.png"
                    page.screenshot(path=str(target), full_page=True)
                    # a 256-colour palette: a third of the size in the repository, still sharp for a reader
                    Image.open(target).convert("RGB").quantize(256, method=Image.Quantize.MAXCOVERAGE,
                                                               dither=Image.Dither.NONE).save(target, optimize=True)
                    saved.append(target)
                for page in sessions.values():
                    page.context.close()
        browser.close()
    return saved



def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "screenshots")
    ap.add_argument("--lang", action="append", help="ja, en (default: both)")
    ap.add_argument("--width", action="append", type=int, help="1280, 390 (default: both)")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="grader-screenshots-") as tmp:
        data, clock = Path(tmp) / "data", Path(tmp) / "clock.txt"
        data.mkdir()
        (data / "roster.csv").write_text(ROSTER, encoding="utf-8")
        clock.write_text("2027-01-10T09:00:00+09:00")
        env = {**os.environ, "GRADER_CLOCK_FILE": str(clock), "GRADER_WORKERS": "2"}
        env.pop("GRADER_ASSETS", None)  # the built-in textures: the same pictures on every machine
        tokens, teacher = demo_term(data, env, clock)
        grader("extension", "grant", "--student", "s1003", "--assignment", "ggsample09", "--due", "2027-01-16T23:59",
               "--reason", "sick note", data=data, env=env)
        proc, url = start(data, env)
        try:
            ids = demo_submissions(url, tokens, clock)
            grader("override", "set", "--student", "s1002", "--assignment", "ggsample09", "--score", "70",
                   "--reason", "oral exam", data=data, env=env)
            who = {"student": tokens["s1001"], "teacher": teacher, "late": tokens["s1004"], "extension": tokens["s1003"],
                   "override": tokens["s1002"]}
            saved = photograph(url, who, pages(ids), args.out,
                               args.lang or ["ja", "en"], args.width or [1280, 390])
        finally:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(30)
    for path in saved:
        print(path.relative_to(ROOT) if path.is_relative_to(ROOT) else path)


if __name__ == "__main__":
    main()
