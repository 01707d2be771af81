"""The result model: the JSON object every front end speaks (``grader grade --json``)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Literal

from pydantic import BaseModel, Field, model_validator

from grader import i18n
from grader.engine.rounding import shares
from grader.i18n import N_, Text, translator


class Status(str, Enum):
    graded = "graded"
    compile_error = "compile_error"
    link_error = "link_error"
    rejected = "rejected"
    timeout = "timeout"
    crashed = "crashed"


# a verdict in words for the gradebook, its comments and the class report (the JSON keeps the short names)
STATUS_WORDS = {"graded": N_("graded"), "compile_error": N_("compile error"), "link_error": N_("link error"),
                "rejected": N_("rejected"), "timeout": N_("timeout"), "crashed": N_("crashed")}


def status_words(status: str, lang: str | None = None) -> str:
    """``status`` (a :class:`Status` value) in words, in ``lang`` (English without one)."""
    return translator(lang)(STATUS_WORDS.get(status, status))


@dataclass(frozen=True)
class Flag:
    """What a flag says, in each place a student reads it."""

    text: str  # the page's explanation
    message: str | None = None  # a clause of the result's message, after the score
    feedback: str | None = None  # a clause of the one-line feedback (grades.csv, Moodle, Gradescope)


# Every flag a result can carry, and what it means in the student's terms (the JSON keeps the
# short names). Clauses appear in this order.
FLAGS = {
    "nonfinite": Flag(N_("Some pixels came out NaN or infinite: look for a division by zero, normalize() of a "
                         "zero vector, or sqrt() / pow() of a negative number."),
                      N_("some pixels are NaN or infinite (check normalize() of zero vectors and divisions)"),
                      N_("some pixels are NaN/Inf")),
    "empty_render": Flag(N_("Nothing was drawn where the object is: every fragment was discarded or left out."),
                         N_("nothing was drawn"), N_("nothing was drawn")),
    "missing_object": Flag(N_("Less than half of the object was drawn.")),
    "reference_nonfinite": Flag(N_("The reference itself is undefined at a few pixels; they were left out of the score.")),
    "retried_after_crash": Flag(N_("The grader's worker failed once while grading this and graded it again; "
                                   "this says nothing about your shader.")),
}
FLAG_TEXT = {name: flag.text for name, flag in FLAGS.items()}  # what the page shows (English; see flag_text)


def flag_text(name: str, lang: str | None = None) -> str:
    """A flag's explanation for the page, in ``lang`` (English without one)."""
    flag = FLAGS.get(name)
    return translator(lang)(flag.text) if flag else f"flag: {name}"


def summary_text(points: float, max_score: float, flags, lang: str | None = None) -> str:
    """A graded result's message: the score (to 0.01, as ``score`` and the cases' points are, so
    that it reads as their sum), then a clause for each flag that has one (in ``lang``; English
    without one, the CLI's and the stored results' language)."""
    _ = translator(lang)
    sep = _(N_("; "))
    return sep.join([f"{round(points, 2):g} / {max_score:g}", *(_(f.message) for n, f in FLAGS.items() if n in flags and f.message)])


def feedback_clauses(flags, lang: str | None = None) -> list[str]:
    """The feedback line's clauses for ``flags``, in :data:`FLAGS` order, in ``lang`` (English without one)."""
    _ = translator(lang)
    return [_(f.feedback) for n, f in FLAGS.items() if n in flags and f.feedback]


def line_prefix(line: int | None, lang: str | None = None) -> str:
    """``"line N: "`` before a message about the student's line N; nothing without a line."""
    return i18n.line_prefix(line, lang)


def _keyed(data: object, field: str, keyed: str) -> object:
    """Before validation: a :class:`~grader.i18n.Text` given as ``field`` becomes its English
    (``field``) and its key and values (``keyed``), so that readers render it in their language."""
    if isinstance(data, dict) and isinstance(data.get(field), Text):
        text = data[field]
        data = {**data, field: text.render(), keyed: text.as_json()}
    return data


class Diagnostic(BaseModel):
    line: int | None = Field(None, description="line in the student's own file, 1-based")
    severity: str = "error"
    message: str = Field(description="English; the driver's own words where the driver said it")
    text: dict | None = Field(None, description="our message as its msgid and values (grader/i18n.py Text), for "
                              "rendering in the reader's language; None for the driver's own words")
    explanation: str | None = Field(None, description="ours beside the message (never instead of it): what it means and "
                                    "what to do; None where the grader has none (grader/engine/explain.py)")
    explanation_text: dict | None = Field(None, description="the explanation as its msgid and values, for rendering in "
                                          "the reader's language")
    candidates: list[str] = Field([], description="the driver's list after 'no matching function ...; candidates are:' "
                                  "(each overload that exists, in the driver's words), folded into this one error")

    @model_validator(mode="before")
    @classmethod
    def _text(cls, data: object) -> object:
        return _keyed(_keyed(data, "message", "text"), "explanation", "explanation_text")

    def render(self, lang: str | None = None) -> str:
        """The message in ``lang``: ours translated, the driver's as it wrote it."""
        return Text.from_json(self.text).render(lang) if self.text else self.message

    def explain(self, lang: str | None = None) -> str | None:
        """Our explanation in ``lang`` (None where there is none)."""
        return Text.from_json(self.explanation_text).render(lang) if self.explanation_text else self.explanation

    def located(self, lang: str | None = None) -> str:
        """The message after ``line N: `` (see :func:`line_prefix`)."""
        return line_prefix(self.line, lang) + self.render(lang)


class CaseResult(BaseModel):
    name: str
    visible: bool
    score: float = Field(description="0..1: how well this case matches the reference (before the grading ramp)")
    weight: float = Field(1.0, description="the case's weight: its share of the grade is weight over all weights")
    points: float | None = Field(None, description="the points this case earned: its share of max_score (weight over all "
                                 "weights) times its own ramped score, rounded within max_points so that they add up to the grade (equal to "
                                 "max_points exactly when the case earned full marks). None where the "
                                 "assignment ramps the mean once (grading.ramp = \"mean\")")
    max_points: float | None = Field(None, description="the most this case can earn: its share of max_score (weight over all "
                                     "weights), rounded so that the cases' add up to max_score")
    ssim: float | None = Field(None, description="mean SSIM over the object's footprint")
    ssim_low: float | None = Field(None, description="low percentile of the SSIM map over the footprint")
    relief: float | None = Field(None, description="correlation of high-pass change magnitudes vs the reference's")
    progress: float | None = Field(None, description="signed correlation of the change from the starter")
    flip: float | None = Field(None, description="mean NVIDIA FLIP error over the footprint")
    nonfinite_pixels: int = 0
    out_of_range_pixels: int = Field(0, description="covered pixels with a finite channel below 0 or above 1 (clamped on screen)")
    coverage: float = Field(1.0, description="share of the reference footprint the student covered")
    footprint_px: int = 0
    excluded_px: int = Field(0, description="footprint pixels where the reference itself is non-finite")
    identical: bool = False

    def short(self, threshold: float = 0.9) -> bool:
        """Whether this case fell short of the reference: it earned less than its worth where each
        case is ramped on its own, else (``ramp = "mean"``, or a result stored before points
        existed) its match is below ``threshold``, the feedback's "differs" line."""
        if self.points is not None and self.max_points is not None:
            return self.points < self.max_points
        return self.score < threshold


class Finding(BaseModel):
    """One thing the grader noticed about a submission, in the student's words (see
    docs/FEEDBACK.md). ``cases`` names visible cases only; hidden evidence is counted."""

    kind: Literal["known_mistake", "measured", "unread_input", "unset_uniform", "nonfinite", "out_of_range", "unlit", "core_profile",
                  "vertex_shader", "wrong_assignment"]
    mistake: str | None = Field(None, description="the known mistake's id (known_mistake only)")
    message: str = Field(description="English text")
    message_ja: str | None = Field(None, description="Japanese text, where the hint or the catalogue has it")
    key: str | None = Field(None, description="the message's msgid (grader/i18n.py), None for a hint from data")
    params: dict[str, str | int | float] = Field({}, description="the msgid's %(name)s values")
    cases: list[str] = Field([], description="visible cases that showed it")
    hidden_cases: int = Field(0, description="hidden cases that showed it (never named)")

    def localized_message(self, lang: str | None) -> str:
        """The finding's text in ``lang``: the hint's own Japanese (``message_ja``), else the
        catalogue's translation of ``key`` with ``params``, else ``message`` (a hint from data
        without a translation); English is ``message``."""
        code = i18n.normalize(lang)
        if code is None or code == i18n.SOURCE_LANGUAGE:
            return self.message
        if code == "ja" and self.message_ja:
            return self.message_ja
        if self.key:
            return Text(self.key, self.params).render(code)
        return self.message

    @property
    def tag(self) -> str:
        """A short id for tables and CSVs: the mistake's id, else the kind (``unread_input:normal``)."""
        if self.kind == "known_mistake":
            return self.mistake or self.kind
        if self.kind == "measured":  # what the measurement found, by its tag (docs/FEEDBACK.md)
            return str(self.params.get("tag", self.kind))
        name = self.params.get("name")
        return f"{self.kind}:{name}" if name else self.kind


def texture_label(assets: str) -> str:
    """What people read about a result's textures (English; translate with ``_()``)."""
    return N_("course textures") if assets == "course" else N_("built-in textures")


class Result(BaseModel):
    assignment: str
    status: Status
    score: float = 0.0
    max_score: float = 100.0
    message: str = ""
    flags: list[str] = Field([], description="warnings about the render; FLAG_TEXT says what each means")
    diagnostics: list[Diagnostic] = []
    cases: list[CaseResult] = []
    assets: str = "builtin"
    textures: str = Field("", description="the texture set that graded it: a fingerprint of the texture files "
                          "(grader.engine.assets.texture_set); empty in a result stored before it was recorded")
    grader_version: str = Field("", description="the grader's version that graded it")
    renderer: str = ""
    source_sha256: str = ""
    render_sha256: str = Field("", description="hash of every case's 8-bit render: equal renders, equal hash")
    notes: list[str] = []
    elapsed_s: float = 0.0
    findings: list[Finding] = Field([], description="what the grader noticed: known mistakes, unread inputs, ...")
    message_text: dict | None = Field(None, description="the message as its msgid and values (grader/i18n.py Text), "
                                      "None where it is the driver's words or the graded summary")
    note_texts: list[dict] = Field([], description="the notes as msgids and values, in the order of notes")

    @model_validator(mode="before")
    @classmethod
    def _texts(cls, data: object) -> object:
        """``message`` and ``notes`` may be given as :class:`~grader.i18n.Text`: the English goes
        in ``message``/``notes``, the keys in ``message_text``/``note_texts``."""
        data = _keyed(data, "message", "message_text")
        if isinstance(data, dict) and any(isinstance(n, Text) for n in data.get("notes") or ()):
            notes = [n if isinstance(n, Text) else Text(str(n)) for n in data["notes"]]
            data = {**data, "notes": [n.render() for n in notes], "note_texts": [n.as_json() for n in notes]}
        return data

    def worths(self) -> list[float]:
        """Each case's "of Y points": the engine's ``max_points``, else (a result stored before
        cases had them) the same split of ``max_score`` by weight."""
        split = shares([c.weight for c in self.cases], self.max_score)
        return [c.max_points if c.max_points is not None else m for c, m in zip(self.cases, split)]

    def for_student(self) -> Result:
        """A copy with hidden cases reduced to a number, their score, weight and points ("hidden case 2":
        a hidden case's own name says what it tests, the moved light or the glossy surface);
        findings kept, naming visible cases only."""
        numbers = iter(range(1, len(self.cases) + 1))
        cases = [c if c.visible else CaseResult(name=f"hidden case {next(numbers)}", visible=False, score=c.score,
                                                weight=c.weight, points=c.points, max_points=c.max_points)
                 for c in self.cases]
        hidden = {c.name for c in self.cases if not c.visible}
        findings = [f if not hidden.intersection(f.cases) else
                    f.model_copy(update={"cases": [n for n in f.cases if n not in hidden],
                                         "hidden_cases": f.hidden_cases + len(hidden.intersection(f.cases))})
                    for f in self.findings]
        return self.model_copy(update={"cases": cases, "findings": findings})

    def with_notes(self, extra: list[Text]) -> Result:
        """A copy with ``extra`` notes after its own (English in ``notes``, the keys in
        ``note_texts``, so that :meth:`localized` renders them in the reader's language)."""
        if not extra:
            return self
        keyed = len(self.note_texts) == len(self.notes)
        return self.model_copy(update={"notes": self.notes + [n.render() for n in extra],
                                       "note_texts": self.note_texts + [n.as_json() for n in extra] if keyed else self.note_texts})

    def localized(self, lang: str | None) -> Result:
        """A copy whose student-facing texts (message, our diagnostics' explanations, notes)
        are in ``lang``, each rendered from its key and values; the driver's own words stay as
        the driver wrote them, and the JSON's fields, names and values are otherwise the same.
        A graded summary is made again in ``lang`` from the score and flags. English (or no
        language) is ``self``; a result stored before messages had keys stays English."""
        code = i18n.normalize(lang)
        if code is None or code == i18n.SOURCE_LANGUAGE:
            return self
        message = self.message
        if self.message_text:
            message = Text.from_json(self.message_text).render(code)
        elif self.status == Status.graded and message == summary_text(self.score, self.max_score, self.flags):
            message = summary_text(self.score, self.max_score, self.flags, code)
        diagnostics = [d.model_copy(update={"message": d.render(code), "explanation": d.explain(code)}) for d in self.diagnostics]
        findings = [f.model_copy(update={"message": f.localized_message(code)}) for f in self.findings]
        notes = [Text.from_json(t).render(code) for t in self.note_texts] if len(self.note_texts) == len(self.notes) \
            else self.notes
        return self.model_copy(update={"message": message, "diagnostics": diagnostics, "findings": findings,
                                       "notes": notes})
