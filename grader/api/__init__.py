"""The grading service: FastAPI routers over the store and the warm worker pool (never GL)."""
