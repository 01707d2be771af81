"""Pydantic models of the HTTP API: the contract clients rely on."""

from __future__ import annotations

from pydantic import BaseModel, Field

from ..result import Result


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


class SubmissionList(BaseModel):
    submissions: list[SubmissionOut]


class RateInfo(BaseModel):
    limit: int
    remaining: int
    window_s: float


class Health(BaseModel):
    status: str


class Ready(BaseModel):
    ready: bool
    workers: int
    queued: int
    detail: str = ""


class Problem(BaseModel):
    detail: str
