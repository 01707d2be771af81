"""The result model: the JSON object every front end speaks (``grader grade --json``)."""

from __future__ import annotations

from enum import Enum

from pydantic import BaseModel, Field


class Status(str, Enum):
    graded = "graded"
    compile_error = "compile_error"
    link_error = "link_error"
    rejected = "rejected"
    timeout = "timeout"
    crashed = "crashed"


# Every flag a result can carry, and what it means in the student's terms (the page shows these;
# the JSON keeps the short names).
FLAG_TEXT = {
    "nonfinite": "Some pixels came out NaN or infinite: look for a division by zero, normalize() of a "
                 "zero vector, or sqrt() / pow() of a negative number.",
    "empty_render": "Nothing was drawn where the object is: every fragment was discarded or left out.",
    "missing_object": "Less than half of the object was drawn.",
    "reference_nonfinite": "The reference itself is undefined at a few pixels; they were left out of the score.",
    "retried_after_crash": "The grader's worker failed once while grading this and graded it again; "
                           "this says nothing about your shader.",
}


class Diagnostic(BaseModel):
    line: int | None = Field(None, description="line in the student's own file, 1-based")
    severity: str = "error"
    message: str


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
