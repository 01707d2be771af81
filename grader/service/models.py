"""Pydantic models of the HTTP API: the contract clients rely on."""

from __future__ import annotations

from pydantic import BaseModel, Field

from grader.engine.result import Result


class SubmissionOut(BaseModel):
    id: str = Field(description="unguessable submission id")
    assignment: str
    state: str = Field(description="queued, running or done")
    student_id: str
    filename: str = ""
    size: int
    created_at: float
    finished_at: float | None = None
    grade_s: float | None = Field(None, description="seconds the worker pool spent on it")
    status: str | None = Field(None, description="the verdict once done (as in `grader grade --json`)")
    score: float | None = None
    result: Result | None = Field(None, description="the `grader grade --json` object; hidden cases reduced to scores for students")
    images: dict[str, dict[str, str]] = Field(default_factory=dict, description="visible case -> {student, reference, diff} URL")
    detail: str | None = Field(None, description="why an unfinished submission waits, e.g. the grader could not "
                                                 "store the result and will retry; null otherwise")
    late_seconds: int = Field(0, description="seconds after the student's due time it was submitted (0: on time)")
    penalty_points: float = Field(0.0, description="points the late policy takes from score")
    final_score: float | None = Field(None, description="score after the late penalty, or the instructor's override; "
                                                        "null until graded (unless overridden)")


class SubmissionList(BaseModel):
    submissions: list[SubmissionOut]


class Regraded(BaseModel):
    assignment: str
    requeued: int = Field(description="finished submissions queued to be graded again")
    unfinished: int = Field(description="submissions still queued or being graded: graded once, by the current rules")


class RateInfo(BaseModel):
    limit: int = Field(description="submissions per student, assignment and window")
    remaining: int = Field(description="what the caller may still submit to this assignment now (both caps counted)")
    window_s: float
    total_limit: int = Field(0, description="submissions per student across all assignments and window; 0: no such cap")
    total_remaining: int | None = Field(None, description="left under the total cap; null when there is none")


class Health(BaseModel):
    status: str


class Ready(BaseModel):
    ready: bool
    workers: int
    queued: int
    detail: str = ""


class Problem(BaseModel):
    detail: str
