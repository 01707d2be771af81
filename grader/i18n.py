"""The students' language: Japanese (the course's) and English.

Every student-facing text is written in English in the code and templates, marked for
extraction, and translated in the gettext catalogue ``grader/locale/<lang>/LC_MESSAGES/
messages.po`` (template ``grader/locale/messages.pot``; ``make messages`` extracts and updates
them, ``babel.cfg`` says which sources are scanned). The ``.po`` files are read at run time with
Babel, so there is no compile step and the wheel ships them as plain data.

API
---

``N_(msgid) -> msgid``
    Marks a string for extraction without translating it (module constants, tables such as
    ``FLAGS``); translate it later with a translator: ``_(FLAGS[name])``.
``LANGUAGES``  ``("ja", "en")``;  ``DEFAULT``  ``"ja"`` (the course is taught in Japanese).
``negotiate(accept_language, supported=LANGUAGES, default=DEFAULT) -> str``
    The best supported language for an ``Accept-Language`` header (q-values honoured,
    ``ja-JP`` matches ``ja``, ``*`` gives ``default``); ``default`` when nothing matches.
``normalize(lang) -> str | None``
    A supported language for a code such as ``"ja"``, ``"en-US"``; ``None`` otherwise.
``translations(lang) -> babel.support.Translations``
    The catalogue (cached); English is the identity (a ``NullTranslations``).
``translator(lang) -> callable``
    ``_ = translator("ja"); _("Compile error")`` — a ``gettext`` for that language; the
    returned callable also has ``.ngettext`` and ``.lang``.
``gettext(msgid, lang)`` / ``ngettext(singular, plural, n, lang)``
    One-off translations.
``say(message, lang)``  a Text rendered, a constant string translated (exact msgid only).
``Text(key, params, line=None)`` / ``text(key, **params)``
    A message with values, kept as its msgid and parameters (results store them so) until a
    reader renders it: ``Text.render(lang)``. Nothing formatted in English is ever matched
    back against the catalogue.
``request_language(accept_language, cookie=None) -> str``
    What the service speaks to one request: the ``lang`` cookie (the page's switch) when it
    names a supported language, else :func:`negotiate` on the header; a request with no
    ``Accept-Language`` at all (curl, scripts, the CLI's contract) gets English.
``jinja_translations()``
    For ``env.install_gettext_translations(jinja_translations(), newstyle=True)``: its
    ``gettext`` reads the language from the template context's ``lang`` variable, so one
    Jinja2 environment serves every language.

Strings with values use ``%(name)s`` placeholders, formatted after translation:
``_("%(n)d submissions left") % {"n": 3}``, or kept as a :class:`Text` until a reader renders them. Driver (compiler) log text is never passed through
here: only our own explanations beside it are translated.
"""

from __future__ import annotations

import io
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Union

if TYPE_CHECKING:
    from babel.support import NullTranslations

LOCALE_DIR = Path(__file__).parent / "locale"
DOMAIN = "messages"
LANGUAGES: tuple[str, ...] = ("ja", "en")
DEFAULT = "ja"
#: The language the messages are written in (no catalogue needed).
SOURCE_LANGUAGE = "en"


def N_(msgid: str) -> str:
    """Mark ``msgid`` for extraction; return it unchanged (translate later)."""
    return msgid


def normalize(lang: str | None, supported: Iterable[str] = LANGUAGES) -> str | None:
    """``"ja-JP"`` -> ``"ja"``; ``None`` when ``lang`` is not one of ``supported``."""
    if not lang:
        return None
    code = lang.strip().replace("_", "-").lower()
    supported = tuple(supported)
    if code in supported:
        return code
    primary = code.split("-", 1)[0]
    return primary if primary in supported else None


def negotiate(accept_language: str | None, supported: Iterable[str] = LANGUAGES,
              default: str = DEFAULT) -> str:
    """The best of ``supported`` for an ``Accept-Language`` header, else ``default``."""
    supported = tuple(supported)
    if not accept_language:
        return default
    ranked: list[tuple[float, int, str]] = []
    for index, part in enumerate(accept_language.split(",")):
        pieces = part.strip().split(";")
        tag = pieces[0].strip()
        if not tag:
            continue
        q = 1.0
        for param in pieces[1:]:
            key, _, value = param.strip().partition("=")
            if key.strip().lower() == "q":
                try:
                    q = float(value)
                except ValueError:
                    q = 0.0
        if q <= 0:
            continue
        ranked.append((-q, index, tag))
    for _q, _i, tag in sorted(ranked):
        if tag == "*":
            return default
        found = normalize(tag, supported)
        if found:
            return found
    return default


@cache
def translations(lang: str | None) -> NullTranslations:
    """The catalogue for ``lang`` (read from its ``.po`` once); identity for English/unknown.

    Babel is imported here, when a text is first translated, and not with this module: every
    grading worker and command imports this module for :class:`Text`, and most never translate."""
    from babel.messages.mofile import write_mo
    from babel.messages.pofile import read_po
    from babel.support import NullTranslations, Translations

    code = normalize(lang)
    if code is None or code == SOURCE_LANGUAGE:
        return NullTranslations()
    po = LOCALE_DIR / code / "LC_MESSAGES" / f"{DOMAIN}.po"
    if not po.is_file():
        return NullTranslations()
    with po.open("rb") as fh:
        catalog = read_po(fh, locale=code, domain=DOMAIN)
    buf = io.BytesIO()
    write_mo(buf, catalog, use_fuzzy=False)
    buf.seek(0)
    return Translations(fp=buf, domain=DOMAIN)


class _Translator:
    """A ``gettext`` callable bound to one language."""

    def __init__(self, lang: str):
        self.lang = normalize(lang) or DEFAULT
        self._t = translations(self.lang)

    def __call__(self, msgid: str) -> str:
        return self._t.gettext(msgid) if msgid else msgid

    def gettext(self, msgid: str) -> str:
        return self(msgid)

    def ngettext(self, singular: str, plural: str, n: int) -> str:
        """A plural entry of the catalogue, else the English form for ``n`` translated as a
        message of its own (both forms marked with ``N_``)."""
        found = self._t.ngettext(singular, plural, n)
        return self(found) if found in (singular, plural) else found

    @property
    def translations(self) -> NullTranslations:
        return self._t


@cache
def translator(lang: str | None) -> Callable[[str], str]:
    """A ``gettext`` callable for ``lang`` (``None``/unknown -> English, the source)."""
    return _Translator(normalize(lang) or SOURCE_LANGUAGE)


def gettext(msgid: str, lang: str | None) -> str:
    return translator(lang)(msgid)


def ngettext(singular: str, plural: str, n: int, lang: str | None) -> str:
    return translator(lang).ngettext(singular, plural, n)


# --- messages with values: a key and its parameters, rendered by each reader ---------------------

Value = Union["Text", str, int, float]


@dataclass(frozen=True)
class Text:
    """A message for a person, kept as its msgid (``key``) and values until a reader renders it
    in their language: nothing is formatted in English first and translated back. A value may
    be a Text itself (a diagnostic inside a link error's sentence), rendered in the same
    language; a value that is the driver's or the student's own words is a plain string and
    stays as it is. ``line`` puts ``"line N: "`` (``"N 行目: "``) before it."""

    key: str
    params: Mapping[str, Value] = field(default_factory=dict)
    line: int | None = None

    def render(self, lang: str | None = None) -> str:
        """The message in ``lang`` (English without one); the English form where the catalogue's
        translation does not take these values."""
        values = {k: v.render(lang) if isinstance(v, Text) else v for k, v in self.params.items()}
        translated = translator(lang)(self.key)
        try:
            text = translated % values if values else translated
        except (KeyError, ValueError, TypeError):
            text = self.key % values if values else self.key
        return line_prefix(self.line, lang) + text

    def __str__(self) -> str:
        return self.render()

    def __hash__(self) -> int:  # params is a dict: hash what it says
        return hash((self.key, self.line, self.render()))

    def __contains__(self, part: str) -> bool:
        """Whether the English says ``part`` (``"undeclared" in diagnostic.message``)."""
        return part in self.render()

    def as_json(self) -> dict:
        """``{"key", "params"[, "line"]}``, nested Texts as such objects: what a stored result keeps."""
        out: dict = {"key": self.key, "params": {k: v.as_json() if isinstance(v, Text) else v
                                                 for k, v in self.params.items()}}
        if self.line is not None:
            out["line"] = self.line
        return out

    @classmethod
    def from_json(cls, data: dict) -> Text:
        params = {k: cls.from_json(v) if isinstance(v, dict) else v for k, v in (data.get("params") or {}).items()}
        return cls(str(data["key"]), params, data.get("line"))


def say(message: Text | str, lang: str | None) -> str:
    """A message in ``lang``: a :class:`Text` rendered, a plain string looked up as a msgid (a
    constant such as a stored detail; text the catalogue does not have, the driver's words or
    an older English result, stays as it is)."""
    return message.render(lang) if isinstance(message, Text) else gettext(message, lang)


def text(key: str, **params: Value) -> Text:
    """``Text(key, params)``: ``text(N_("file is %(size)s bytes"), size="70,000")``."""
    return Text(key, params)


def line_prefix(line: int | None, lang: str | None = None) -> str:
    """``"line N: "`` (``"N 行目: "``) before a message about the student's line N."""
    if not line:
        return ""
    return translator(lang)(N_("line %(line)s: ")) % {"line": line}


def request_language(accept_language: str | None, cookie: str | None = None) -> str:
    """The language for one request: the switch's cookie, else the header, else English."""
    chosen = normalize(cookie)
    if chosen:
        return chosen
    if not accept_language or not accept_language.strip():
        return SOURCE_LANGUAGE
    return negotiate(accept_language)


def jinja_translations():
    """gettext/ngettext for Jinja2's i18n extension that follow the context's ``lang``, for
    ``env.install_gettext_translations(jinja_translations(), newstyle=True)``. Jinja2 is imported
    by the template modules that call this, not by every process that imports this module."""
    from jinja2 import pass_context

    class JinjaTranslations:
        @pass_context
        def gettext(self, context, message: str) -> str:
            return translator(context.get("lang"))(message)

        @pass_context
        def ngettext(self, context, singular: str, plural: str, n: int) -> str:
            return translator(context.get("lang")).ngettext(singular, plural, n)

    return JinjaTranslations()


__all__ = ["N_", "LANGUAGES", "DEFAULT", "LOCALE_DIR", "negotiate", "normalize",
           "translations", "translator", "gettext", "ngettext", "Text", "text", "say", "line_prefix",
           "request_language", "jinja_translations"]
