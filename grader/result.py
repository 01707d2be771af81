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
    flags: list[str] = []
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
