"""CSV that a spreadsheet opens as data, never as formulas.

A cell that begins with ``=``, ``+``, ``-``, ``@``, a tab or a carriage return is a formula to
Excel, LibreOffice and Google Sheets: a roster name such as ``=HYPERLINK("http://x/?"&A1)``
would run on the instructor's machine. Following OWASP's rule for CSV injection, such a cell
gets a leading single quote, which spreadsheets read as "this is text". Numbers (``-1.5``,
``+3``, ``-2e-3``) are left alone so that scores stay numbers.

Every CSV the project writes for people goes through :func:`writer` (the API's grades.csv and
``grader bulk``'s grades.csv). Moodle's worksheet is the exception: it is written back with
Moodle's own bytes by ``grader.instructor.lms.worksheet``.
"""

from __future__ import annotations

import csv
import re
from collections.abc import Iterable
from typing import Any

BOM = "\ufeff"  # first in a file, it makes Excel read the CSV as UTF-8 (Japanese names)
FORMULA_START = ("=", "+", "-", "@", "\t", "\r")
_NUMBER = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")


def safe_cell(value: Any) -> Any:
    """``value`` with a leading ``'`` if a spreadsheet would read it as a formula; numbers and
    non-strings unchanged."""
    if isinstance(value, str) and value.startswith(FORMULA_START) and not _NUMBER.fullmatch(value):
        return "'" + value
    return value


class SafeWriter:
    """A ``csv.writer`` whose every cell passes through :func:`safe_cell`."""

    def __init__(self, fh, **kwargs: Any):
        self._w = csv.writer(fh, **kwargs)

    def writerow(self, row: Iterable[Any]) -> Any:
        return self._w.writerow([safe_cell(v) for v in row])

    def writerows(self, rows: Iterable[Iterable[Any]]) -> None:
        for row in rows:
            self.writerow(row)


def writer(fh, **kwargs: Any) -> SafeWriter:
    return SafeWriter(fh, **kwargs)
