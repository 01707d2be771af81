"""The engine: renders, metrics, scores, findings, references (grader/engine)."""
