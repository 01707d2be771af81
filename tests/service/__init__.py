"""The web service: API, pages, LTI, the dispatcher (grader/service)."""
