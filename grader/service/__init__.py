"""The grading service: FastAPI app, settings, dependencies, JSON routes and pages, the
dispatcher over a grading pool, and the store. It never touches GL."""
