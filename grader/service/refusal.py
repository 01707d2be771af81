"""An HTTP refusal whose message keeps its key and values (:class:`grader.i18n.Text`), so that
the app answers it in the caller's language without matching English back to the catalogue."""

from __future__ import annotations

from fastapi import HTTPException

from grader.i18n import Text


class Refusal(HTTPException):
    """``HTTPException`` with ``text``; ``detail`` is its English (what logs and tests read)."""

    def __init__(self, status_code: int, text: Text, headers: dict[str, str] | None = None):
        super().__init__(status_code, text.render(), headers=headers)
        self.text = text


def message_of(exc: HTTPException) -> Text | str:
    """What to say for ``exc``: its Text when it has one, else its (constant) detail."""
    return exc.text if isinstance(exc, Refusal) else exc.detail
