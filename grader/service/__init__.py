"""The grading service: FastAPI app, dependencies, JSON routes and pages (and the upload and
view helpers both use), the dispatcher over a grading pool, and the store. Its settings are
:class:`grader.settings.Settings`. It never touches GL."""
