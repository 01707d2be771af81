"""GLSL out of a Moodle "Online text" submission.

Moodle's download holds ``<prefix>_assignsubmission_onlinetext/onlinetext.html``: the page is
``<!DOCTYPE html><html><head><meta charset="UTF-8"></head><body>`` + ``format_text()`` of the
text the student typed or pasted + ``</body></html>`` (moodle/moodle
mod/assign/submission/onlinetext/locallib.php, ``get_files``). The worksheet's "Online text"
column holds the same text before ``format_text`` (``get_editor_text``). The editor (Atto,
TinyMCE) turns pasted source into paragraphs and ``<br>`` line breaks, indentation into
``&nbsp;``, and ``<`` into ``&lt;``; a plain-text submission (FORMAT_PLAIN) keeps its newlines
and gains ``<br />`` before each. The text is read back the way a browser shows it: one line per
paragraph or break, ``<pre>`` verbatim, entities decoded, other tags dropped, so that the
compiler's line numbers are the lines the student sees on the page.
"""

from __future__ import annotations

import re
from html.parser import HTMLParser

_BLOCKS = {"p", "div", "pre", "li", "ul", "ol", "h1", "h2", "h3", "h4", "h5", "h6", "tr", "table",
           "blockquote", "section", "article", "header", "footer", "dd", "dt"}
_SKIP = {"script", "style", "head", "title"}
GLSL_MAIN = re.compile(r"\bvoid\s+main\s*\(")


class _Text(HTMLParser):
    """Lines as a browser lays them out: a ``<br>`` ends the current line (an empty one too), a
    block starts and ends one, and a block or break with nothing after it adds no line."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.lines: list[str] = []
        self.cur: str | None = None  # the open line, None between lines
        self.pre = 0
        self.skip = 0

    def _end_line(self, even_empty: bool = False) -> None:
        if self.cur is not None or even_empty:
            self.lines.append(self.cur or "")
        self.cur = None

    def handle_starttag(self, tag, attrs):
        if tag in _SKIP:
            self.skip += 1
        elif tag == "br":
            self._end_line(even_empty=True)
        elif tag in _BLOCKS:
            self._end_line()
            if tag == "pre":
                self.pre += 1

    def handle_startendtag(self, tag, attrs):
        if tag == "br":
            self._end_line(even_empty=True)

    def handle_endtag(self, tag):
        if tag in _SKIP:
            self.skip = max(0, self.skip - 1)
        elif tag in _BLOCKS:
            if tag == "pre":
                self.pre = max(0, self.pre - 1)
            self._end_line()

    def handle_data(self, data):
        if self.skip:
            return
        if self.pre:
            chunks = data.replace("\r\n", "\n").replace("\r", "\n").split("\n")
            for i, chunk in enumerate(chunks):
                if i:
                    self._end_line(even_empty=True)
                    self.cur = ""
                self.cur = (self.cur or "") + chunk.replace("\xa0", " ")
            return
        # outside <pre> a newline in the HTML is white space, as a browser shows it; white space
        # alone opens no line, a no-break space does (TinyMCE's empty paragraph is <p>&nbsp;</p>)
        text = re.sub(r"[\r\n\t ]+", " ", data)
        if self.cur is None and not text.replace(" ", ""):
            return
        self.cur = (self.cur or "") + text.replace("\xa0", " ")

    def close(self) -> None:
        super().close()
        self._end_line()


def html_to_text(html: str) -> str:
    """The text a browser shows for ``html``, one line per paragraph or line break."""
    p = _Text()
    p.feed(html)
    p.close()
    lines = [ln.rstrip() for ln in p.lines]
    while lines and not lines[-1].strip():
        lines.pop()
    return "\n".join(lines) + "\n" if lines else ""


def glsl_from_onlinetext(data: bytes) -> str | None:
    """The shader in an online-text submission (``onlinetext.html`` bytes or the raw editor
    HTML), or None when the text holds no ``void main(``."""
    text = html_to_text(data.decode("utf-8", errors="replace"))
    return text if GLSL_MAIN.search(text) else None
