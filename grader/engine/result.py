"""The result model: the JSON object every front end speaks (``grader grade --json``)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from pydantic import BaseModel, Field


class Status(str, Enum):
    graded = "graded"
    compile_error = "compile_error"
    link_error = "link_error"
    rejected = "rejected"
    timeout = "timeout"
    crashed = "crashed"


@dataclass(frozen=True)
class Flag:
    """What a flag says, in each place a student reads it."""

    text: str  # the page's explanation
    message: str | None = None  # a clause of the result's message, after the score
    feedback: str | None = None  # a clause of the one-line feedback (grades.csv, Moodle, Gradescope)


# Every flag a result can carry, and what it means in the student's terms (the JSON keeps the
# short names). Clauses appear in this order.
FLAGS = {
    "nonfinite": Flag("Some pixels came out NaN or infinite: look for a division by zero, normalize() of a "
                      "zero vector, or sqrt() / pow() of a negative number.",
                      "some pixels are NaN or infinite (check normalize() of zero vectors and divisions)",
                      "some pixels are NaN/Inf"),
    "empty_render": Flag("Nothing was drawn where the object is: every fragment was discarded or left out.",
                         "nothing was drawn", "nothing was drawn"),
    "missing_object": Flag("Less than half of the object was drawn."),
    "reference_nonfinite": Flag("The reference itself is undefined at a few pixels; they were left out of the score."),
    "retried_after_crash": Flag("The grader's worker failed once while grading this and graded it again; "
                                "this says nothing about your shader."),
}
FLAG_TEXT = {name: flag.text for name, flag in FLAGS.items()}  # what the page shows


def summary_text(points: float, max_score: float, flags) -> str:
    """A graded result's message: the score, then a clause for each flag that has one."""
    return "; ".join([f"{points:.1f} / {max_score:g}", *(f.message for n, f in FLAGS.items() if n in flags and f.message)])


def feedback_clauses(flags) -> list[str]:
    """The feedback line's clauses for ``flags``, in :data:`FLAGS` order."""
    return [f.feedback for n, f in FLAGS.items() if n in flags and f.feedback]


def line_prefix(line: int | None) -> str:
    """``"line N: "`` before a message about the student's line N; nothing without a line."""
    return f"line {line}: " if line else ""


class Diagnostic(BaseModel):
    line: int | None = Field(None, description="line in the student's own file, 1-based")
    severity: str = "error"
    message: str

    def located(self) -> str:
        """The message after ``line N: `` (see :func:`line_prefix`)."""
        return line_prefix(self.line) + self.message


class CaseResult(BaseModel):
    name: str
    visible: bool
    score: float = Field(description="0..1 credit for this case")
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
    renderer: str = ""
    source_sha256: str = ""
    render_sha256: str = Field("", description="hash of every case's 8-bit render: equal renders, equal hash")
    notes: list[str] = []
    elapsed_s: float = 0.0

    def for_student(self) -> "Result":
        """A copy with hidden cases reduced to their name and score."""
        cases = [c if c.visible else CaseResult(name=c.name, visible=False, score=c.score)
                 for c in self.cases]
        return self.model_copy(update={"cases": cases})
