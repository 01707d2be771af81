"""The long-running processes: ``grader serve`` (the FastAPI service over its pool) and
``grader worker`` (a Celery grading worker). Both build one :class:`~grader.settings.Settings`
from the environment and their flags and hand it down; neither writes the environment."""

from __future__ import annotations

from typing import Annotated

import typer
import uvicorn

from grader.cli.common import AssetsOpt, DataOpt, console, course, setting
from grader.service.store import Store

app = typer.Typer()


@app.command()
def worker(concurrency: Annotated[int, typer.Option("--concurrency", "-c", help="grading processes on this machine")] = 2,
           loglevel: Annotated[str, typer.Option("--loglevel")] = "INFO",
           assets: AssetsOpt = None, data: DataOpt = None) -> None:
    """Run a Celery grading worker (broker: $GRADER_BROKER_URL); each process keeps a warm sandbox
    and grades with the course's textures (those of --data, a copy of the service's data
    directory's course.json being enough)."""
    s, c = course(data, assets=assets)
    console.print(f"grading worker: {c.texture_label}" + (f" ({c.assets})" if c.assets else ""), markup=False)
    # imported here, not above: Celery is the ``distributed`` extra, which only this command needs
    from grader.sandbox import celery as celery_mod

    # Celery's prefork children are forked from this process: they hold these settings too
    celery_mod.configure(s).worker_main(["worker", "--concurrency", str(concurrency), "--loglevel", loglevel])


@app.command()
def serve(host: Annotated[str, typer.Option("--host")] = "127.0.0.1", port: Annotated[int, typer.Option("--port")] = 8000,
          data: DataOpt = None, assets: AssetsOpt = None,
          workers: Annotated[int, typer.Option("--workers", "-j", help="grading workers (0: one per core, plus one)")] = setting("workers"),
          demo: Annotated[bool, typer.Option("--demo", help="create a demo roster and print its tokens")] = False) -> None:
    """Run the grading service (FastAPI + uvicorn over the warm worker pool)."""
    s, c = course(data, assets=assets)
    if workers:  # -j 0: $GRADER_WORKERS, else per core
        s = s.model_copy(update={"workers": workers})
    if demo:
        _demo_roster(s.data_dir)
    console.print(f"grading service on [bold]http://{host}:{port}/[/bold] (API docs at /docs; data in {s.data_dir}; "
                  f"{c.texture_label}{f' {c.assets}' if c.assets else ''}; language {c.language}; time zone {c.timezone})")
    # a request head must arrive within GRADER_HEADER_TIMEOUT s; idle keep-alive ends after 5 s
    from grader.service.app import create_app  # here: every other command starts without FastAPI's import time
    from grader.service.server import uvicorn_options

    uvicorn.run(create_app(s), host=host, port=port, log_level="warning", **uvicorn_options(s))


def _demo_roster(data_dir) -> None:
    """A demo student and instructor, their tokens printed (``serve --demo``)."""
    store = Store(data_dir)
    student = store.upsert_user("demo-student", "Demo Student", "demo@example.org")
    teacher = store.upsert_user("demo-instructor", "Demo Instructor", role="instructor")
    console.print(f"demo student token:    [bold]{store.issue_token(student)}[/bold]")
    console.print(f"demo instructor token: [bold]{store.issue_token(teacher)}[/bold]")
    store.close()
