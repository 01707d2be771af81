"""Gradescope autograder ``results.json`` for one graded submission."""

from __future__ import annotations

from grader.engine.result import Result


def results_json(result: Result, feedback: str) -> dict:
    """The Gradescope results format: overall score, one test per case (hidden cases shown after publishing)."""
    n = max(len(result.cases), 1)
    per_case = result.max_score / n
    tests = [{"name": c.name, "score": round(c.score * per_case, 2), "max_score": round(per_case, 2),
              "visibility": "visible" if c.visible else "after_published",
              "output": f"SSIM {c.ssim:.4f}" if c.ssim is not None else ""} for c in result.cases]
    diag = "\n".join(f"line {d.line}: {d.message}" if d.line else d.message for d in result.diagnostics)
    return {"score": result.score, "output": feedback + ("\n" + diag if diag else ""), "tests": tests,
            "extra_data": {"status": result.status.value, "flags": result.flags, "assets": result.assets}}
