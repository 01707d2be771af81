"""The grader's settings: one typed object for the service, the Celery worker and the CLI.

Below every room that configures: it imports nothing of ``grader`` but one constant of the
engine, the language names of :mod:`grader.i18n` and :class:`~grader.errors.GraderError`, so
sandbox, db, course, service, instructor and cli import it without bending the one-way flow.
The README's settings table lists every variable; ``course.json`` in the data directory is a
source too (:class:`CourseFileSource`), below the environment.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any, ClassVar

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, PydanticBaseSettingsSource, SettingsConfigDict

from grader import i18n
from grader.engine.intake import DEFAULT_MAX_BYTES
from grader.errors import GraderError

# A submission may use this many times what grading the assignment's own reference costs its
# worker (CPU seconds of all its threads; wall seconds on a GPU): a budget that means the same on
# a fast or slow, idle or saturated machine. About 7 CPU s for ggsample09 on the 2-core CI VM.
DEFAULT_BUDGET_REFS = 80.0
REFERENCE_COST_CAP_S = 0.5  # a measured reference cost counts at most this much: every budget is bounded
DEFAULT_TIMEOUT_S: float | None = None  # a budget in plain seconds instead (GRADER_TIMEOUT, --timeout): lab runs and tests
DEFAULT_BROKER_URL = "redis://127.0.0.1:6379/0"  # where a Celery worker looks when GRADER_BROKER_URL is unset
DEFAULT_ASSIGNMENT = "ggsample09"  # the one place it is written: every default assignment reads it
COURSE_FILE = "course.json"  # the course's settings in the data directory (grader.course.settings writes it)
COURSE_KEYS = ("assets", "language", "timezone", "assignments")  # what course.json may set
COURSE_FIELDS = {"assignments": "course_assignments"}  # a course.json key that is another Settings field's name


class CourseFileError(GraderError, ValueError):
    """A ``course.json`` that cannot be used (unreadable, an unknown time zone or language, a
    texture folder that is not there): every ``Settings()`` of that data directory refuses to start."""


def course_file(data_dir: Path) -> Path:
    return Path(data_dir) / COURSE_FILE


def read_course_file(data_dir: Path) -> dict[str, str]:
    """What ``course.json`` sets, as stored (values that are empty left out; {} without a file);
    a file that is not a JSON object of strings is a :class:`CourseFileError`."""
    where = course_file(data_dir)
    try:
        raw = json.loads(where.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return {}
    except (OSError, ValueError) as exc:
        raise CourseFileError(f"cannot read {where}: {exc}") from None
    if not isinstance(raw, dict) or any(not isinstance(raw.get(k) or "", str) for k in COURSE_KEYS):
        raise CourseFileError(f"{where} is not a course settings file")
    return {k: raw[k] for k in COURSE_KEYS if raw.get(k)}


def course_assets(data_dir: Path, stored: str) -> str:
    """The stored texture folder as every process reads it: absolute, or relative to the data directory."""
    folder = Path(stored)
    return str(folder if folder.is_absolute() else (Path(data_dir) / folder).resolve())


def zone_known(zone: str) -> bool:
    from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

    try:
        ZoneInfo(zone)
    except (ZoneInfoNotFoundError, ValueError):
        return False
    return True


class CourseFileSource(PydanticBaseSettingsSource):
    """``course.json`` of the data directory as a settings source, below keyword arguments and the
    environment (``GRADER_ASSETS``, ``GRADER_LANGUAGE``, ``GRADER_TIMEZONE`` override it) and
    above the defaults: a bare ``celery -A grader.sandbox.celery worker`` grades with the course's
    textures too. The data directory is the one the higher sources name (else the default). A
    value that cannot be used stops the process now, with the file named (never a 500 later)."""

    def get_field_value(self, field: Any, field_name: str) -> tuple[Any, str, bool]:
        return None, field_name, False  # unused: __call__ reads the file whole

    def __call__(self) -> dict[str, Any]:
        data_dir = Path(self.current_state.get("data_dir") or self.settings_cls.model_fields["data_dir"].default)
        stored = read_course_file(data_dir)
        where = course_file(data_dir)
        if "timezone" in stored and not zone_known(stored["timezone"]):
            raise CourseFileError(f"{where}: unknown time zone {stored['timezone']!r} (use an IANA name such as Asia/Tokyo)")
        if "language" in stored and i18n.normalize(stored["language"]) is None:
            raise CourseFileError(f"{where}: unknown language {stored['language']!r}: use one of {', '.join(i18n.LANGUAGES)}")
        if "assets" in stored:
            stored["assets"] = course_assets(data_dir, stored["assets"])
            if not Path(stored["assets"]).is_dir():
                raise CourseFileError(f"{where}: the course's texture folder {stored['assets']} does not exist")
        fields = {COURSE_FIELDS.get(k, k): v for k, v in stored.items()}
        return {k: v for k, v in fields.items() if k not in self.current_state}


class Settings(BaseSettings):
    """Every ``GRADER_*`` setting, read from the environment once (an empty value counts as
    unset); keyword arguments, by field name, override it.

    Who builds one: ``grader serve`` and ``grader worker`` build ``Settings(data_dir=...,
    assets=..., workers=...)`` from their flags (:meth:`with_overrides`) and hand that object
    down instead of writing ``os.environ``: to the FastAPI app (``create_app(settings)``, the
    ``get_settings`` dependency), the dispatcher, :func:`grader.sandbox.open_pool` (what spawned
    sandbox workers need travels in :class:`~grader.sandbox.PoolConfig`) and the Celery app
    (:func:`grader.sandbox.celery.configure`; Celery's prefork children are forked from the
    process that configured it, so they hold the same object). ``grader bulk`` and the CLI's
    one-shader commands build one for their pool from their flags. ``celery -A
    grader.sandbox.celery worker``, started without our CLI, has only the environment: the
    Celery module builds ``Settings()`` when ``celery -A`` asks it for its app.

    What stays with the engine: ``GRADER_ASSIGNMENTS``, ``GRADER_CACHE`` and the ``GRADER_ASSETS``
    fallback (used only when a caller passes no folder) are read by :mod:`grader.engine.config`,
    when the engine needs them. Importing this object there would make the engine, a library
    that runs without the service (``grader.grade``, the lab tools, spawned workers, an installed
    wheel), depend on a front end's configuration, and each process must see the value its
    environment has now (tests point ``GRADER_ASSIGNMENTS`` at a folder for one pool).
    """

    model_config = SettingsConfigDict(env_prefix="GRADER_", env_ignore_empty=True, populate_by_name=True, frozen=True)

    # --- the service ---------------------------------------------------------------------------
    data_dir: Path = Path("submissions")  # GRADER_DATA_DIR: SQLite, sources, pictures
    assets: str | None = None  # GRADER_ASSETS: the course's texture folder; None: built-in textures
    workers: int = 0  # GRADER_WORKERS: local grading workers; 0: one per core, plus one
    budget_refs: float = Field(DEFAULT_BUDGET_REFS, validation_alias="GRADER_BUDGET")  # budget per submission, in references
    timeout_s: float | None = Field(DEFAULT_TIMEOUT_S, validation_alias="GRADER_TIMEOUT")  # or in plain seconds

    @property
    def budget_bound_s(self) -> float:
        """The largest budget of one try (as :attr:`grader.sandbox.PoolConfig.budget_bound_s`)."""
        return self.timeout_s if self.timeout_s is not None else self.budget_refs * REFERENCE_COST_CAP_S
    max_bytes: int = DEFAULT_MAX_BYTES  # GRADER_MAX_BYTES: upload limit (413 above it)
    rate_limit: int = 30  # GRADER_RATE_LIMIT: per student, assignment and hour (0: no cap)
    # GRADER_RATE_LIMIT_TOTAL: per student across all assignments and hour (0: no such cap); 8 x 30 would be 240
    rate_limit_total: int = 60
    rate_window_s: ClassVar[float] = 3600.0  # the rate limits' window (not a setting)
    session_days: float = 30  # GRADER_SESSION_DAYS: how long a page log-in lasts
    wait_s: float = Field(30.0, validation_alias="GRADER_WAIT")  # how long ?wait=true and the page wait for a verdict
    default_assignment: str = DEFAULT_ASSIGNMENT  # GRADER_DEFAULT_ASSIGNMENT: the page's first choice, the pools' default
    # readiness needs this much free space in data_dir (and a write there to succeed)
    min_free_mb: int = 64  # GRADER_MIN_FREE_MB
    # seconds between tries to store a result the disk refused; the last one repeats while it lasts
    store_retry_s: Annotated[tuple[float, ...], NoDecode] = Field((1.0, 5.0, 30.0, 60.0), validation_alias="GRADER_STORE_RETRY")
    # how long a write waits for the database's write lock (another process holding it) before the
    # request is answered 503 with Retry-After; reads never wait for it (WAL)
    db_busy_s: float = Field(5.0, validation_alias="GRADER_DB_BUSY")
    # the course's time zone: times without an offset are read in it, and every time a person sees is shown in it
    timezone: str = "Asia/Tokyo"  # GRADER_TIMEZONE
    # the language of instructor outputs (worksheet comments, feedback pages, report.html, grades.csv,
    # Gradescope's output); None: the course's (grader course set --language), else English
    language: str | None = None  # GRADER_LANGUAGE
    # the assignments the course uses (grader course set --assignments a,b; course.json): the only ones
    # students see and upload to; empty: every installed assignment
    course_assignments: Annotated[tuple[str, ...], NoDecode] = Field((), validation_alias="GRADER_COURSE_ASSIGNMENTS")
    # tests only: a file holding the ISO time that is "now" for the course's rules (grader/course/clock.py)
    clock_file: Path | None = None  # GRADER_CLOCK_FILE
    # a connection must send a whole request head within this many seconds (slow or stuck clients)
    header_timeout_s: float = Field(10.0, validation_alias="GRADER_HEADER_TIMEOUT")
    # a term change from another process (the CLI) reaches the LMS poster when it next looks at the
    # audit log, this often; the page's and the API's changes tell it at once (grader.course.changes)
    course_poll_s: float = Field(5.0, gt=0, validation_alias="GRADER_COURSE_POLL")

    # --- LTI 1.3 (docs/LTI.md) -----------------------------------------------------------------
    # GRADER_PUBLIC_URL: the service's address as browsers and the LMS see it (https://grader.example.org):
    # the LTI URLs (login, launch, keys, deep linking) are built on it; None: each request's own scheme and Host
    public_url: str | None = None
    # seconds between tries to post a score the LMS did not take (comma-separated; the last one repeats)
    lti_retry_s: Annotated[tuple[float, ...], NoDecode] = Field((10.0, 60.0, 300.0, 1800.0), validation_alias="GRADER_LTI_RETRY")

    # --- scale-out on Celery -------------------------------------------------------------------
    broker_url: str | None = None  # GRADER_BROKER_URL: the service grades on Celery workers when set
    result_url: str | None = None  # GRADER_RESULT_URL: Celery's result backend; None: the broker
    inflight: int = 32  # GRADER_INFLIGHT: tasks the service keeps in flight on Celery
    max_tasks_per_child: int = 1000  # GRADER_MAX_TASKS_PER_CHILD: a Celery worker process is replaced after this many
    # GRADER_VISIBILITY_TIMEOUT: seconds before a dead worker's unacknowledged task is handed out
    # again; None: two task time limits plus 30 s (grader.sandbox.celery)
    visibility_timeout: int | None = None

    @classmethod
    def settings_customise_sources(cls, settings_cls: type[BaseSettings], init_settings: PydanticBaseSettingsSource,
                                   env_settings: PydanticBaseSettingsSource, dotenv_settings: PydanticBaseSettingsSource,
                                   file_secret_settings: PydanticBaseSettingsSource) -> tuple[PydanticBaseSettingsSource, ...]:
        """Keyword arguments, then the environment, then the data directory's ``course.json``."""
        return init_settings, env_settings, CourseFileSource(settings_cls), dotenv_settings, file_secret_settings

    @field_validator("store_retry_s", "lti_retry_s", mode="before")
    @classmethod
    def _seconds_list(cls, value: Any) -> Any:
        """``"1,5,30,60"``: a comma-separated list; one with no number in it is ``(60,)``."""
        if isinstance(value, str):
            return tuple(float(x) for x in value.split(",") if x.strip()) or (60.0,)
        return value

    @field_validator("course_assignments", mode="before")
    @classmethod
    def _names(cls, value: Any) -> Any:
        """``"ggsample09,phong"``: a comma-separated list of assignment names."""
        if isinstance(value, str):
            return tuple(x.strip() for x in value.split(",") if x.strip())
        return value

    @classmethod
    def with_overrides(cls, **overrides: Any) -> Settings:
        """The environment's settings with ``overrides`` on top, leaving out those that are None
        (a command-line flag that was not given)."""
        return cls(**{k: v for k, v in overrides.items() if v is not None})
