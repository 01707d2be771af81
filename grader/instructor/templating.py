"""The Jinja2 environment of the instructor outputs (report.html, the students' feedback pages).

Why Jinja2 and not strings: every HTML the grader writes comes from a template with
autoescaping, so a student's name or the driver's words can never become markup, and the same
template serves every language through the i18n extension (``{{ _("...") }}``, ``{% trans %}``),
which Babel extracts with the service's templates (babel.cfg). The language is the template
context's ``lang`` (:func:`grader.i18n.jinja_translations`), as on the service's pages.
"""

from __future__ import annotations

import base64
from functools import cache
from pathlib import Path

from jinja2 import Environment, FileSystemLoader, pass_context, select_autoescape

from grader import i18n

TEMPLATES = Path(__file__).parent / "templates"


def data_uri(data: bytes | None) -> str:
    """A picture inline (the outputs are single files): PNG or JPEG by its first bytes."""
    if not data:
        return ""
    mime = "image/png" if data[:4] == b"\x89PNG" else "image/jpeg"
    return f"data:{mime};base64,{base64.b64encode(data).decode()}"


@pass_context
def _message(context, text):
    """``{{ text|msg }}``: a :class:`~grader.i18n.Text` (or a constant msgid) in the output's language."""
    return i18n.say(text, context.get("lang")) if isinstance(text, (str, i18n.Text)) else text


@cache
def environment() -> Environment:
    env = Environment(loader=FileSystemLoader(str(TEMPLATES)), autoescape=select_autoescape(["html"]),
                      extensions=["jinja2.ext.i18n"], trim_blocks=True, lstrip_blocks=True)
    env.policies["ext.i18n.trimmed"] = True  # as Babel extracts {% trans %} blocks
    env.install_gettext_translations(i18n.jinja_translations(), newstyle=True)  # type: ignore[attr-defined]
    env.filters["data_uri"] = data_uri
    env.filters["msg"] = _message
    return env


def render(name: str, lang: str | None, **context) -> str:
    """Template ``name`` in ``lang`` (English without one)."""
    return environment().get_template(name).render(lang=i18n.normalize(lang) or i18n.SOURCE_LANGUAGE, **context)
