"""The course's settings, kept once in the data directory: which textures grade it, the language
its instructor outputs are written in, and its time zone.

Why a file in the data directory: the service, its Celery workers, ``grader grade``, ``grader
bulk``, the Gradescope package, ``grader refs`` and ``grader calibrate`` must all grade with the
same textures and speak the same language, and the one thing they already share is ``--data``
(default ``$GRADER_DATA_DIR``, else ``submissions/``). An instructor who runs ``grader bulk``
where the service runs therefore gets the service's course without repeating a flag. The file is
``course.json`` (plain JSON, written atomically), so that a Gradescope package can carry one and a
person can read it; it holds no secrets.

What overrides it: a command's own flag (``--assets``, ``--lang``), then ``GRADER_ASSETS``,
``GRADER_LANGUAGE`` and ``GRADER_TIMEZONE``. An override that differs from the course's value is
said out loud (:attr:`Course.warnings`; every command prints them on stderr, the service logs
them), because a silent one is how a class came to be graded on the built-in textures while its
students had seen the course's.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

from grader import i18n
from grader.engine.assets import AssetError, resolve
from grader.fileio import atomic_write
from grader.settings import COURSE_FILE, CourseFileError, Settings, course_assets, course_file, read_course_file, zone_known

__all__ = ["COURSE_FILE", "Course", "CourseError", "Stored", "applied", "course", "load", "path", "save"]
DEFAULT_TIMEZONE = Settings.model_fields["timezone"].default  # the one default: Settings' (Asia/Tokyo)
DEFAULT_LANGUAGE = i18n.SOURCE_LANGUAGE  # a data directory with no course set speaks as it always did


class CourseError(CourseFileError):
    """A course setting that cannot be used (a folder without the textures, an unknown language)."""


@dataclass(frozen=True)
class Stored:
    """What ``course.json`` holds; None: not set. ``assets`` is absolute, or relative to the data
    directory (a Gradescope package's ``assets/`` beside its ``course.json``)."""

    assets: str | None = None
    language: str | None = None
    timezone: str | None = None
    assignments: str | None = None  # the assignments the course uses, comma-separated; None: every installed one


@dataclass(frozen=True)
class Course:
    """The settings every channel uses, after the overrides: ``assets`` None is the built-in
    textures. ``source`` says where each value came from (``course``, ``flag``,
    ``environment``, ``default``), for ``grader course show`` and the warnings."""

    assets: str | None
    language: str
    timezone: str
    source: dict[str, str] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    @property
    def texture_label(self) -> str:
        """What people read about the textures: "course textures" or "built-in textures"."""
        return "course textures" if self.assets else "built-in textures"


def path(data_dir: Path) -> Path:
    return course_file(data_dir)


def load(data_dir: Path) -> Stored:
    """The stored settings (all None where no course was set); a file that is not ours is an error
    (:func:`grader.settings.read_course_file`, which every ``Settings()`` reads too)."""
    return Stored(**read_course_file(data_dir))


def save(data_dir: Path, *, assets: str | None = None, language: str | None = None,
         timezone: str | None = None, assignments: str | None = None) -> Stored:
    """Set the given settings (None: keep the stored one), checked before anything is written:
    the folder must serve the default assignment's textures, the language be one we have, the
    zone be one the system knows. The folder is stored absolute."""
    old = load(data_dir)
    new = Stored(assets=_checked_assets(assets) if assets is not None else old.assets,
                 language=_checked_language(language) if language is not None else old.language,
                 timezone=_checked_zone(timezone) if timezone is not None else old.timezone,
                 assignments=_checked_assignments(assignments) if assignments is not None else old.assignments)
    Path(data_dir).mkdir(parents=True, exist_ok=True)
    body = {k: v for k, v in asdict(new).items() if v is not None}
    atomic_write(path(data_dir), (json.dumps(body, indent=2, ensure_ascii=False) + "\n").encode())
    return new


def _checked_assets(folder: str) -> str:
    from grader.engine import assignment as assignment_mod
    from grader.engine.assets import load_image

    try:
        chosen = resolve(folder)
        a = assignment_mod.load(Settings.model_fields["default_assignment"].default)
        for tex in a.spec.textures:
            load_image(chosen, tex)
    except (AssetError, OSError, ValueError) as exc:
        raise CourseError(str(exc)) from None
    return str(chosen.folder)


def _checked_language(lang: str) -> str:
    code = i18n.normalize(lang)
    if code is None:
        raise CourseError(f"unknown language {lang!r}: use one of {', '.join(i18n.LANGUAGES)}")
    return code


def _checked_assignments(names: str) -> str | None:
    """``"ggsample09,phong"`` as stored: each one installed, each once; ``""``: every installed one."""
    from grader.engine.assignment import available

    chosen = list(dict.fromkeys(n.strip() for n in names.split(",") if n.strip()))
    unknown = [n for n in chosen if n not in available()]
    if unknown:
        raise CourseError(f"no assignment {', '.join(map(repr, unknown))}: installed are {', '.join(available())}")
    return ",".join(chosen) or None


def _checked_zone(zone: str) -> str:
    if not zone_known(zone):
        raise CourseError(f"unknown time zone {zone!r} (use an IANA name such as Asia/Tokyo)")
    return zone


def _stored_assets(data_dir: Path, stored: Stored) -> str | None:
    return None if stored.assets is None else course_assets(data_dir, stored.assets)


def _given(settings: Settings, name: str, stored: str | None) -> str | None:
    """The value of ``name`` the environment or a keyword gave ``settings`` (None: none did).
    ``course.json`` is a settings source too, so a value equal to the course's counts as the course's."""
    value = getattr(settings, name)
    if name not in settings.model_fields_set or value is None:
        return None
    return None if stored is not None and str(value) == str(stored) else value


def course(settings: Settings, *, assets: str | None = None, lang: str | None = None) -> Course:
    """The course of ``settings.data_dir`` with the overrides on top: ``assets`` and ``lang`` are a
    command's flags; ``settings.assets``, ``.language`` and ``.timezone`` are the environment's
    (``GRADER_ASSETS``, ``GRADER_LANGUAGE``, ``GRADER_TIMEZONE``, or a service's own flags)."""
    stored = load(settings.data_dir)
    stored_assets = _stored_assets(settings.data_dir, stored)
    env_language = _given(settings, "language", stored.language)
    picks = {
        "assets": _pick("assets", assets, _given(settings, "assets", stored_assets),
                        stored_assets, None, "GRADER_ASSETS", "--assets"),
        "language": _pick("language", _checked_language(lang) if lang else None,
                          _checked_language(env_language) if env_language else None,
                          stored.language, DEFAULT_LANGUAGE, "GRADER_LANGUAGE", "--lang"),
        "timezone": _pick("timezone", None, _given(settings, "timezone", stored.timezone),
                          stored.timezone, DEFAULT_TIMEZONE, "GRADER_TIMEZONE", ""),
    }
    warnings = [w for _, _, w in picks.values() if w]
    values = {k: v for k, (v, _, _) in picks.items()}
    return Course(values["assets"], values["language"], values["timezone"],
                  source={k: s for k, (_, s, _) in picks.items()}, warnings=warnings)


def _pick(name: str, flag, env, stored, default, env_name: str, flag_name: str):
    """(value, where from, a warning or None): the flag, else the environment, else the course,
    else the default. Overriding a course value that differs is a warning naming the override."""
    value, source, by = (flag, "flag", flag_name) if flag is not None else \
        (env, "environment", env_name) if env is not None else \
        (stored, "course", "") if stored is not None else (default, "default", "")
    warning = None
    if by and stored is not None and str(value) != str(stored):
        warning = f"{by} {value} overrides the course's {name} ({stored}); this run does not grade as the course does"
    elif by and stored is None and name == "assets":
        warning = f"{by} {value}: the course sets no textures (grader course set --assets DIR makes it the course's)"
    return value, source, warning


def applied(settings: Settings, course_: Course) -> Settings:
    """``settings`` with the course's textures and time zone, for the pools and the service."""
    return settings.model_copy(update={"assets": course_.assets, "timezone": course_.timezone,
                                       "language": course_.language})
